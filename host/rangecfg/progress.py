"""Progress on standard error for the commands that run for seconds (synth, calibrate from files), with
rich.progress. Shown only where standard error is a terminal, as rich decides (FORCE_TERMINAL and the like
included): the JSON on standard output, and a log or a pipe that standard error goes to, stay clean."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator


def _console():
    from rich.console import Console

    return Console(stderr=True)


@contextlib.contextmanager
def bar(description: str, total: int, unit: str) -> Iterator[Callable[[int], None]]:
    """A bar of `total` `unit`s ("frames", "images"); yields advance(n=1). Where standard error is no
    terminal, advance does nothing and nothing is printed."""
    console = _console()
    if not console.is_terminal:
        yield lambda n=1: None
        return
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TaskProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    columns = (TextColumn("{task.description}"), BarColumn(), TaskProgressColumn(), MofNCompleteColumn(),
               TextColumn(unit), TimeElapsedColumn(), TextColumn("elapsed,"), TimeRemainingColumn(), TextColumn("left"))
    with Progress(*columns, console=console, refresh_per_second=5) as p:
        task = p.add_task(description, total=total)
        yield lambda n=1: p.advance(task, n)


@contextlib.contextmanager
def status(what: str) -> Iterator[None]:
    """A spinner for a step of unknown length (solving a calibration), at a terminal only."""
    console = _console()
    if not console.is_terminal:
        yield
        return
    with console.status(what):
        yield
