"""Errors a user can cause: the CLI prints them without a traceback and exits 2."""


class UsageError(Exception):
    """Bad input from the user (argument, file, value); exit code 2."""


class Failure(Exception):
    """The command could not do its work (device, network); exit code 1."""
