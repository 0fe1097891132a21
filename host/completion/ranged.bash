# Generated from `ranged --help` by tools/gen_docs.py; do not edit.
# bash completion for ranged.

_ranged() {
    local cur=${COMP_WORDS[COMP_CWORD]} prev=${COMP_WORDS[COMP_CWORD-1]}
    case $prev in
        -c|--config|--jsonl|--summary-json) compopt -o filenames 2>/dev/null; COMPREPLY=($(compgen -f -- "$cur")); return ;;
        --source|--left|--right|--frames|--box|--size-m) COMPREPLY=(); return ;;
    esac
    COMPREPLY=($(compgen -W '-h --help -c --config --source --left --right --jsonl --fast --loop --frames --console --summary-json --box --size-m --check-config --print-register-map --print-fault-table --print-config-schema --list-cameras --propose-class colour --version' -- "$cur"))
}
complete -F _ranged ranged
