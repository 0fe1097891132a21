"""Shell completions from the same parsers as the man pages (tools/gen_man.py): bash and zsh for rangecfg,
bash for ranged. tools/gen_docs.py writes them and --check compares them."""

from __future__ import annotations

import re
from pathlib import Path

from gen_man import ROOT, Command, DaemonHelp, Option, commands, daemon_help, rangecfg_parser, read_daemon_help

HEADER = "# Generated from {what} by tools/gen_docs.py; do not edit."


def value_kind(o: Option) -> str:
    """What a value completes to, as the bash script reads it: words, with @files for file names too."""
    if not o.metavar:
        return ""
    return " ".join((["@files"] if o.files else []) + o.values) or "@none"


def bash_table(name: str, doc: str, rows: dict[str, str]) -> list[str]:
    out = [f"# {doc}", f"{name}() {{", '    case "$1" in']
    out += [f"        '{key}') echo '{value}' ;;" for key, value in rows.items() if value]
    return out + ["    esac", "}", ""]


BASH_REPLY = r'''# COMPREPLY: the words of $1 (@files: file names too, @none: nothing) that begin with $2.
_rangecfg_reply() {
    local words=" $1 "
    COMPREPLY=()
    if [[ $words == *" @files "* ]]; then
        compopt -o filenames 2>/dev/null
        COMPREPLY=($(compgen -f -- "$2"))
    fi
    words=${words// @files / }
    words=${words// @none / }
    COMPREPLY+=($(compgen -W "$words" -- "$2"))
}
'''

BASH_MAIN = r'''_rangecfg() {
    local cur=${COMP_WORDS[COMP_CWORD]} path="" npos=0 i w kind
    # The command path (e.g. "config init") and how many positionals follow it, up to the cursor.
    for ((i = 1; i < COMP_CWORD; i++)); do
        w=${COMP_WORDS[i]}
        if [[ $w == -* ]]; then
            kind=$(_rangecfg_value "$path|$w")
            if [[ -n $kind ]]; then
                # The option's value is the next word: the one being completed, or one to skip.
                if ((i + 1 == COMP_CWORD)); then
                    _rangecfg_reply "$kind" "$cur"
                    return
                fi
                ((i++))
            fi
        elif [[ " $(_rangecfg_subs "$path") " == *" $w "* ]]; then
            path=${path:+$path }$w
            npos=0
        else
            ((npos++))
        fi
    done
    if [[ $cur == -* ]]; then
        _rangecfg_reply "$(_rangecfg_opts "$path")" "$cur"
        return
    fi
    kind=$(_rangecfg_subs "$path")
    [[ -n $kind ]] || kind=$(_rangecfg_positional "$path|$npos")
    _rangecfg_reply "$kind" "$cur"
}
complete -F _rangecfg rangecfg
'''


def rangecfg_bash(tree: list[Command]) -> str:
    subs = {" ".join(c.path): " ".join(c.subcommands) for c in tree}
    opts = {" ".join(c.path): " ".join(n for o in c.options for n in o.names) for c in tree}
    values = {f"{' '.join(c.path)}|{n}": value_kind(o) for c in tree for o in c.options for n in o.names}
    positional = {f"{' '.join(c.path)}|{i}": value_kind(o) for c in tree for i, o in enumerate(c.positionals)}
    out = [HEADER.format(what="rangecfg's argparse parser"), "# bash completion for rangecfg.", ""]
    out += bash_table("_rangecfg_subs", "The sub-commands of a command path.", subs)
    out += bash_table("_rangecfg_opts", "The options of a command path.", opts)
    out += bash_table("_rangecfg_value", "What the value of PATH|OPTION completes to (empty: it takes none).", values)
    out += bash_table("_rangecfg_positional", "What positional N of PATH|N completes to.", positional)
    return "\n".join(out) + BASH_REPLY + "\n" + BASH_MAIN


def zsh_text(text: str) -> str:
    """Help text inside a single-quoted _arguments spec."""
    return re.sub(r"([\[\]\\])", r"\\\1", text).replace("'", "'\\''")


def zsh_action(o: Option, fn: str) -> str:
    if o.files and o.values:
        return fn  # a helper offering both (generated beside the command's function)
    if o.values:
        return "(" + " ".join(o.values) + ")"
    return "_files" if o.files else " "


def zsh_name(o: Option) -> str:
    """The value's name as zsh shows it (and in a helper's name): no separators, no brackets."""
    return re.sub(r"\W", "_", o.metavar.lower()).strip("_") or "value"


def zsh_option(o: Option, fn: str) -> str:
    names = o.names[0] if len(o.names) == 1 else "{" + ",".join(o.names) + "}"
    prefix = "'*'" if o.repeat else f"'({' '.join(o.names)})'" if len(o.names) > 1 else ""
    value = f"{':' if o.optional_value else ''}:{zsh_name(o)}:{zsh_action(o, fn)}" if o.metavar else ""
    return f"{prefix}{names}'[{zsh_text(o.help)}]{value}'"


def zsh_function(c: Command) -> list[str]:
    fn = "_rangecfg" + "".join("_" + p.replace("-", "_") for p in c.path)
    helpers = [o for o in c.options + c.positionals if o.files and o.values]
    out = []
    for o in helpers:
        out += [f"{fn}_{zsh_name(o)}() {{",
                f"    _alternative 'words:{zsh_name(o)}:({' '.join(o.values)})' 'files:file:_files'", "}", ""]
    specs = [zsh_option(o, f"{fn}_{zsh_name(o)}") for o in c.options]
    specs += [f"'{i + 1}:{zsh_name(o)}:{zsh_action(o, f'{fn}_{zsh_name(o)}')}'" for i, o in enumerate(c.positionals)]
    if c.subcommands:
        specs += ["'1: :->command'", "'*:: :->args'"]
    out += [f"{fn}() {{", "    local curcontext=$curcontext state line", "    _arguments -C \\"]
    out += [f"        {s} \\" for s in specs[:-1]] + [f"        {specs[-1]}" + (" && return" if c.subcommands else "")]
    if c.subcommands:
        described = " ".join(f"'{n}:{zsh_text(h)}'" for n, h in c.subcommands.items())
        calls = " ".join(f"({n}) {fn}_{n.replace('-', '_')} ;;" for n in c.subcommands)
        out += ["    case $state in", f"        command) local -a cmds=({described})",
                "            _describe -t commands command cmds ;;",
                f"        args) case $words[1] in {calls} esac ;;", "    esac"]
    return out + ["}", ""]


def rangecfg_zsh(tree: list[Command]) -> str:
    out = ["#compdef rangecfg", HEADER.format(what="rangecfg's argparse parser"), ""]
    for c in reversed(tree):
        out += zsh_function(c)
    return "\n".join(out) + '_rangecfg "$@"\n'


RANGED_BASH = r'''_ranged() {
    local cur=${COMP_WORDS[COMP_CWORD]} prev=${COMP_WORDS[COMP_CWORD-1]}
    case $prev in
        {files}) compopt -o filenames 2>/dev/null; COMPREPLY=($(compgen -f -- "$cur")); return ;;
        {others}) COMPREPLY=(); return ;;
    esac
    COMPREPLY=($(compgen -W '{options}' -- "$cur"))
}
complete -F _ranged ranged
'''


def ranged_bash(h: DaemonHelp) -> str:
    def names(pick: bool) -> str:
        return "|".join(n for o in h.options if o.metavar and o.files == pick for n in o.names)

    body = RANGED_BASH.replace("{files}", names(True)).replace("{others}", names(False))
    body = body.replace("{options}", " ".join(n for o in h.options for n in o.names))
    return "\n".join([HEADER.format(what="`ranged --help`"), "# bash completion for ranged.", "", body])


def generated(ranged: str) -> dict[Path, str]:
    """The completions, by the path each is committed at."""
    tree = list(commands(rangecfg_parser()))
    out = ROOT / "host" / "completion"
    return {out / "rangecfg.bash": rangecfg_bash(tree), out / "_rangecfg": rangecfg_zsh(tree),
            out / "ranged.bash": ranged_bash(read_daemon_help(daemon_help(ranged)))}
