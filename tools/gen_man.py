"""The man pages, from the parsers: rangecfg's argparse tree and the daemon's `ranged --help`.

tools/gen_docs.py writes (and with --check compares) what generated() returns; tools/gen_completion.py
builds the shell completions from the same commands() and daemon_options().
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# This checkout's rangecfg, not whichever copy the interpreter has installed.
sys.path.insert(0, str(ROOT / "host"))

# Parser defaults read these; a generated file must not depend on who ran the generator.
ENV_DEFAULTS = ("RANGECFG_CONFIG", "RANGECFG_MODBUS")
# Option values that are not file names; any other text value completes as a file, as bash does by default.
NOT_FILES = {"board", "dictionary", "modbus", "paper", "size", "object", "key", "value"}
# Left-aligned and unhyphenated: option names and commands must not break at a hyphen.
PAGE_SETUP = (".nh", ".ad l")
OPTION_RE = re.compile(r"(?<![\w-])--?[A-Za-z][\w-]*")


@dataclass
class Option:
    """One option or positional argument, as the man page and the completions need it."""

    names: list[str]  # empty for a positional
    metavar: str  # "" when it takes no value
    help: str
    values: list[str] = field(default_factory=list)  # words its value completes to
    files: bool = False  # its value may be a file name
    optional_value: bool = False
    repeat: bool = False


@dataclass
class Command:
    """One node of rangecfg's command tree: the root, a command or a sub-command."""

    path: tuple[str, ...]
    help: str
    description: str
    usage: str
    epilog: str
    options: list[Option]
    positionals: list[Option]
    subcommands: dict[str, str]  # name -> one-line help


def rangecfg_parser() -> argparse.ArgumentParser:
    from rangecfg import cli

    saved = {k: os.environ.pop(k) for k in ENV_DEFAULTS if k in os.environ}
    try:
        return cli.build_parser()
    finally:
        os.environ.update(saved)


def _subparsers(p: argparse.ArgumentParser) -> argparse._SubParsersAction | None:
    return next((a for a in p._actions if isinstance(a, argparse._SubParsersAction)), None)


def _words(a: argparse.Action) -> list[str]:
    if a.choices:
        return [str(c) for c in a.choices]
    if a.dest == "scene":
        from rangecfg.synth import PRESETS

        return list(PRESETS)
    return []


def _option(a: argparse.Action) -> Option:
    takes = a.nargs != 0
    words = _words(a) if takes else []
    default_metavar = a.dest.upper() if a.option_strings else a.dest
    metavar = a.metavar or ("{" + ",".join(words) + "}" if a.choices else default_metavar) if takes else ""
    files = takes and not a.choices and a.type not in (int, float) and a.dest not in NOT_FILES
    return Option(list(a.option_strings), metavar, a.help or "", words, files, a.nargs == "?",
                  isinstance(a, argparse._AppendAction))


def _usage(p: argparse.ArgumentParser) -> str:
    # argparse's own usage line, unwrapped: the man page fills it to the reader's width.
    f = p.formatter_class(p.prog, width=10_000)
    f.add_usage(p.usage, p._actions, p._mutually_exclusive_groups, prefix="")
    return f.format_help().strip()


def commands(p: argparse.ArgumentParser, path: tuple[str, ...] = (), help: str = "") -> Iterator[Command]:
    """Every parser in the tree, parents before their sub-commands."""
    sub = _subparsers(p)
    helps = {a.dest: a.help or "" for a in sub._choices_actions} if sub else {}
    plain = [a for a in p._actions if not isinstance(a, argparse._SubParsersAction)]
    yield Command(path, help, p.description or "", _usage(p), p.epilog or "",
                  [_option(a) for a in plain if a.option_strings],
                  [_option(a) for a in plain if not a.option_strings], helps)
    for name, child in (sub.choices.items() if sub else ()):
        yield from commands(child, (*path, name), helps[name])


def examples(epilog: str) -> list[str]:
    """The commands of an `example: A   or   B` epilog."""
    return [e.strip() for e in re.split(r"\s{2,}or\s{2,}", epilog.removeprefix("example:"))]


def esc(text: str) -> str:
    """Text for roff: option names with minus signs, ASCII quotes, no line read as a request."""
    text = text.replace("\\", "\\e").replace("'", "\\(aq")
    text = OPTION_RE.sub(lambda m: m.group(0).replace("-", "\\-"), text)
    return "\\&" + text if text.startswith(".") else text


def code(text: str) -> str:
    return text.replace("\\", "\\e").replace("-", "\\-").replace("'", "\\(aq")


def synopsis(usage: str) -> str:
    # A bracketed group stays on one line when the usage is filled.
    return re.sub(r"\[[^][]*\]", lambda m: m.group(0).replace(" ", "\\ "), code(usage))


def option_item(o: Option) -> list[str]:
    names = ", ".join(f"\\fB{code(n)}\\fR" for n in o.names) if o.names else f"\\fI{code(o.metavar)}\\fR"
    value = f" \\fI{code(o.metavar)}\\fR" if o.names and o.metavar else ""
    value = f" [{value.strip()}]" if o.optional_value else value
    return [".TP", names + value, esc(o.help) if o.help else "(no description)"]


def shell_lines(command: str, width: int = 64) -> list[str]:
    """A long example as shell continuation lines, so that it still pastes as one command."""
    lines = [""]
    for word in command.split(" "):
        if lines[-1] and len(lines[-1]) + len(word) >= width:
            lines[-1] += " \\"
            lines.append("    ")
        lines[-1] += (" " if lines[-1].strip() else "") + word
    return lines


def example_block(epilog: str) -> list[str]:
    if not epilog:
        return []
    lines = [code(line) for e in examples(epilog) for line in shell_lines(e)]
    return [".PP", "Example:", ".PP", ".RS", ".nf", *lines, ".fi", ".RE"]


def command_section(c: Command) -> list[str]:
    text = c.description or c.help
    out = [f'.SS "{" ".join(c.path)}"', ".PP", synopsis(c.usage)]
    out += [".PP", esc(text[0].upper() + text[1:])] if text else []
    for o in c.positionals + [o for o in c.options if "--help" not in o.names]:
        out += option_item(o)
    if c.subcommands:
        out += [".PP", "Sub-commands: " + ", ".join(f"\\fB{n}\\fR" for n in c.subcommands) + "."]
    return out + example_block(c.epilog)


RANGECFG_EXIT = [("0", "success"),
                 ("1", "a failure beyond the command line: a sensor that cannot be reached or refuses a write, "
                       "no data from `monitor`, an image the daemon cannot measure"),
                 ("2", "a usage error or an input that is refused (a bad option value, a scene or calibration "
                       "input that cannot be read); `config check` and `config set`: a config with problems")]
RANGECFG_ENV = [("RANGED", "the daemon `focal` and `registers` run (default: the build tree's, else `ranged` on PATH)"),
                ("RANGECFG_CONFIG", "the config file `config` and `focal` use when none is given"),
                ("RANGECFG_MODBUS", "HOST[:PORT] for `monitor` and `counts` when --modbus is not given")]


def definitions(title: str, rows: list[tuple[str, str]]) -> list[str]:
    out = [f".SH {title}"]
    for term, text in rows:
        out += [".TP", f"\\fB{code(term)}\\fR", re.sub(r"`([^`]+)`", r"\\fB\1\\fR", esc(text))]
    return out


def rangecfg_man(parser: argparse.ArgumentParser, version: str) -> str:
    tree = list(commands(parser))
    root = tree[0]
    name = root.description.rstrip(".")
    out = [".\\\" Generated from rangecfg's argparse parser by tools/gen_docs.py; do not edit.",
           f'.TH RANGECFG 1 "" "rangecfg {version}" "User Commands"', *PAGE_SETUP,
           ".SH NAME", f"rangecfg \\- {esc(name[0].lower() + name[1:])}",
           ".SH SYNOPSIS", synopsis(root.usage),
           ".SH DESCRIPTION", esc(root.description),
           "It writes and checks the daemon's configuration, calibrates cameras, synthesizes test recordings "
           "and watches a running sensor over Modbus TCP or its serial line.",
           "Every command takes \\fB\\-h\\fR, \\fB\\-\\-help\\fR: its options and an example.",
           *example_block(root.epilog), ".SH COMMANDS"]
    for c in tree[1:]:
        out += command_section(c)
    out += definitions("ENVIRONMENT", RANGECFG_ENV) + definitions("EXIT STATUS", RANGECFG_EXIT)
    out += [".SH SEE ALSO", "\\fBranged\\fR(8);", "/usr/share/doc/ranged/config.md (every configuration key),",
            "/usr/share/doc/ranged/modbus.md (the register map)."]
    return "\n".join(out) + "\n"


# The daemon: its --help is the one definition of its options.


def daemon_help(ranged: str) -> str:
    return subprocess.run([ranged, "--help"], capture_output=True, text=True, check=True).stdout


def _help_column(rows: list[str]) -> int:
    """Where the option descriptions start: the commonest column after a gap of two spaces."""
    cols = [m.end() for row in rows if (m := re.search(r"\S {2,}(?=\S)", row))]
    return max(set(cols), key=cols.count)


def _daemon_option(spec: str, help: str) -> Option:
    """One row of the option table: `-c, --config FILE`, `--left/--right URI`, `--fast`."""
    *head, last = spec.split(" ")
    metavar = last if head and not last.startswith("-") else ""
    names = re.findall(r"--?[\w-]+", " ".join(head) if metavar else spec)
    return Option(names, metavar, help, files=bool(re.search("FILE|PATH", metavar)))


@dataclass
class DaemonHelp:
    """`ranged --help`, read: the usage's forms, the option table and the example."""

    forms: list[str]
    options: list[Option]
    example: str


def _forms(usage: list[str]) -> tuple[list[str], list[Option]]:
    """The usage block: the main form (wrapped over lines) and the other forms with what each does."""
    forms = [usage[0].removeprefix("usage:").strip()]
    options = []
    for line in usage[1:]:
        if line.lstrip().startswith("["):
            forms[0] += " " + line.strip()
            continue
        form, *rest = re.split(r"\s{2,}", line.strip(), maxsplit=1)
        forms.append(form)
        options.append(Option([form.split()[1]], "", rest[0] if rest else ""))
    return forms, options


def read_daemon_help(text: str) -> DaemonHelp:
    lines = text.splitlines()
    usage = lines[:lines.index("")]
    rows = [line for line in lines[len(usage):] if line.startswith("  ")]
    col = _help_column([r for r in rows if r.startswith("  -")])
    options = [Option(["-h", "--help"], "", "print the usage, the options and an example, and exit")]
    for row in rows:
        if row.startswith("  -"):
            options.append(_daemon_option(row[:col].strip(), row[col:].strip()))
        else:
            options[-1].help += " " + row.strip()
    forms, others = _forms(usage)
    for o in others:
        o.help = o.help or {"--version": "print the version and exit"}.get(o.names[0], "")
    example = next((line for line in lines if line.startswith("example:")), "")
    return DaemonHelp(forms, options + others, example)


def readme_exit_table(readme: str) -> list[tuple[str, str]]:
    """The daemon's exit statuses, from README.md's `| exit status | when |` table."""
    lines = readme.splitlines()
    start = lines.index("| exit status | when |") + 2
    rows = []
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        status, when = (cell.strip() for cell in line.strip("|").split("|"))
        rows.append((status, when))
    return rows


RANGED_DESCRIPTION = (
    "ranged measures the distance to objects of known size with one camera (pinhole model) or depth with two "
    "(stereo block matching), counts objects crossing lines, and reports over a serial line, Modbus TCP and RTU "
    "and GPIO outputs. An output is energized while all is well: an alarm, any fault, stale frames, a missing "
    "calibration, start-up and exit de-energize it. It is a proximity warning device, not a certified safety "
    "function. It runs as the systemd service ranged.service; run in the foreground with \\fB\\-\\-console\\fR "
    "to watch a configuration work.")
RANGED_FILES = [
    ("/etc/ranged/ranged.toml", "the configuration read when -c is not given"),
    ("/var/lib/ranged", "the state folder (`[state] path`): counts.json and settings.json, the zone settings "
                        "written over Modbus"),
    ("/usr/share/ranged/config.schema.json", "the configuration schema, as `ranged --print-config-schema` prints it"),
]


def ranged_man(h: DaemonHelp, version: str, readme: str) -> str:
    out = [".\\\" Generated from `ranged --help` and README.md's exit statuses by tools/gen_docs.py; do not edit.",
           f'.TH RANGED 8 "" "ranged {version}" "System Administration"', *PAGE_SETUP,
           ".SH NAME", "ranged \\- camera proximity sensor daemon: distance, zones, counts over serial, Modbus "
           "and GPIO", ".SH SYNOPSIS"]
    for i, form in enumerate(h.forms):
        out += ([".br"] if i else []) + [synopsis(form)]
    out += [".SH DESCRIPTION", RANGED_DESCRIPTION, ".SH OPTIONS"]
    for o in h.options:
        out += option_item(o)
    out += example_block(h.example)
    out += definitions("EXIT STATUS", readme_exit_table(readme)) + definitions("FILES", RANGED_FILES)
    out += [".SH SEE ALSO", "\\fBrangecfg\\fR(1), \\fBsystemctl\\fR(1), \\fBjournalctl\\fR(1);",
            "/usr/share/doc/ranged/ (config.md: every configuration key, faults.md: the fault codes, "
            "modbus.md: the register map)."]
    return "\n".join(out) + "\n"


def generated(ranged: str) -> dict[Path, str]:
    """The man pages, by the path each is committed at."""
    from rangecfg import __version__

    version = subprocess.run([ranged, "--version"], capture_output=True, text=True, check=True).stdout.split()[-1]
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    return {ROOT / "docs" / "man" / "rangecfg.1": rangecfg_man(rangecfg_parser(), __version__),
            ROOT / "docs" / "man" / "ranged.8": ranged_man(read_daemon_help(daemon_help(ranged)), version, readme)}
