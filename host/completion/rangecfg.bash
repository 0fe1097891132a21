# Generated from rangecfg's argparse parser by tools/gen_docs.py; do not edit.
# bash completion for rangecfg.

# The sub-commands of a command path.
_rangecfg_subs() {
    case "$1" in
        '') echo 'synth calibrate focal teach pattern config monitor counts cameras snapshot view registers' ;;
        'calibrate') echo 'mono stereo' ;;
        'config') echo 'init check show overrides set' ;;
    esac
}

# The options of a command path.
_rangecfg_opts() {
    case "$1" in
        '') echo '-h --help --version' ;;
        'synth') echo '-h --help -o --output --frames --fps --exposure --size --seed --baseline-m --format' ;;
        'calibrate') echo '-h --help' ;;
        'calibrate mono') echo '-h --help --camera --images --board --square-m --marker-m --dictionary -o --output --report --min-views --no-reject --preview --max-frames --timeout-s' ;;
        'calibrate stereo') echo '-h --help --camera --left --right --board --square-m --marker-m --dictionary -o --output --report --min-views --no-reject --preview --max-frames --timeout-s' ;;
        'focal') echo '-h --help -c --config --object --distance-m -o --output' ;;
        'teach') echo '-h --help -c --config --object --box --size-m --other-size-m --distance-m -o --output --png' ;;
        'pattern') echo '-h --help --board --square-m --marker-m --dictionary --marker --size-m --paper -o --output' ;;
        'config') echo '-h --help' ;;
        'config init') echo '-h --help --use --camera -o --output --force' ;;
        'config check') echo '-h --help' ;;
        'config show') echo '-h --help --effective' ;;
        'config overrides') echo '-h --help --clear --apply' ;;
        'config set') echo '-h --help' ;;
        'monitor') echo '-h --help --modbus --serial --mqtt --username --password-file --ca-file -c --config --baud --json --plot --seconds --count' ;;
        'counts') echo '-h --help --modbus --line --unit' ;;
        'cameras') echo '-h --help --json' ;;
        'snapshot') echo '-h --help --url -c --config -o --output' ;;
        'view') echo '-h --help --url -c --config --no-browser' ;;
        'registers') echo '-h --help --json' ;;
    esac
}

# What the value of PATH|OPTION completes to (empty: it takes none).
_rangecfg_value() {
    case "$1" in
        'synth|-o') echo '@files' ;;
        'synth|--output') echo '@files' ;;
        'synth|--frames') echo '@none' ;;
        'synth|--fps') echo '@none' ;;
        'synth|--exposure') echo '@none' ;;
        'synth|--size') echo '@none' ;;
        'synth|--seed') echo '@none' ;;
        'synth|--baseline-m') echo '@none' ;;
        'synth|--format') echo 'video png' ;;
        'calibrate mono|--camera') echo '@files' ;;
        'calibrate mono|--images') echo '@files' ;;
        'calibrate mono|--board') echo '@none' ;;
        'calibrate mono|--square-m') echo '@none' ;;
        'calibrate mono|--marker-m') echo '@none' ;;
        'calibrate mono|--dictionary') echo '@none' ;;
        'calibrate mono|-o') echo '@files' ;;
        'calibrate mono|--output') echo '@files' ;;
        'calibrate mono|--report') echo '@files' ;;
        'calibrate mono|--min-views') echo '@none' ;;
        'calibrate mono|--max-frames') echo '@none' ;;
        'calibrate mono|--timeout-s') echo '@none' ;;
        'calibrate stereo|--camera') echo '@files' ;;
        'calibrate stereo|--left') echo '@files' ;;
        'calibrate stereo|--right') echo '@files' ;;
        'calibrate stereo|--board') echo '@none' ;;
        'calibrate stereo|--square-m') echo '@none' ;;
        'calibrate stereo|--marker-m') echo '@none' ;;
        'calibrate stereo|--dictionary') echo '@none' ;;
        'calibrate stereo|-o') echo '@files' ;;
        'calibrate stereo|--output') echo '@files' ;;
        'calibrate stereo|--report') echo '@files' ;;
        'calibrate stereo|--min-views') echo '@none' ;;
        'calibrate stereo|--max-frames') echo '@none' ;;
        'calibrate stereo|--timeout-s') echo '@none' ;;
        'focal|-c') echo '@files' ;;
        'focal|--config') echo '@files' ;;
        'focal|--object') echo '@none' ;;
        'focal|--distance-m') echo '@none' ;;
        'focal|-o') echo '@files' ;;
        'focal|--output') echo '@files' ;;
        'teach|-c') echo '@files' ;;
        'teach|--config') echo '@files' ;;
        'teach|--object') echo '@none' ;;
        'teach|--box') echo '@files' ;;
        'teach|--size-m') echo '@none' ;;
        'teach|--other-size-m') echo '@none' ;;
        'teach|--distance-m') echo '@none' ;;
        'teach|-o') echo '@files' ;;
        'teach|--output') echo '@files' ;;
        'teach|--png') echo '@files' ;;
        'pattern|--board') echo '@none' ;;
        'pattern|--square-m') echo '@none' ;;
        'pattern|--marker-m') echo '@none' ;;
        'pattern|--dictionary') echo '@none' ;;
        'pattern|--marker') echo '@none' ;;
        'pattern|--size-m') echo '@none' ;;
        'pattern|--paper') echo '@none' ;;
        'pattern|-o') echo '@files' ;;
        'pattern|--output') echo '@files' ;;
        'config init|--use') echo 'mono stereo count' ;;
        'config init|--camera') echo '@files' ;;
        'config init|-o') echo '@files' ;;
        'config init|--output') echo '@files' ;;
        'config overrides|--apply') echo '@files' ;;
        'monitor|--modbus') echo '@none' ;;
        'monitor|--serial') echo '@files' ;;
        'monitor|--mqtt') echo '@files' ;;
        'monitor|--username') echo '@files' ;;
        'monitor|--password-file') echo '@files' ;;
        'monitor|--ca-file') echo '@files' ;;
        'monitor|-c') echo '@files' ;;
        'monitor|--config') echo '@files' ;;
        'monitor|--baud') echo '@none' ;;
        'monitor|--plot') echo '@files' ;;
        'monitor|--seconds') echo '@none' ;;
        'monitor|--count') echo '@none' ;;
        'counts|--modbus') echo '@none' ;;
        'counts|--line') echo '@none' ;;
        'counts|--unit') echo '@none' ;;
        'snapshot|--url') echo '@files' ;;
        'snapshot|-c') echo '@files' ;;
        'snapshot|--config') echo '@files' ;;
        'snapshot|-o') echo '@files' ;;
        'snapshot|--output') echo '@files' ;;
        'view|--url') echo '@files' ;;
        'view|-c') echo '@files' ;;
        'view|--config') echo '@files' ;;
    esac
}

# What positional N of PATH|N completes to.
_rangecfg_positional() {
    case "$1" in
        'synth|0') echo '@files demo approach fast crowd flicker intruder distances multi empty crossing stereo-approach outline marker' ;;
        'focal|0') echo '@files' ;;
        'teach|0') echo '@files' ;;
        'config check|0') echo '@files' ;;
        'config show|0') echo '@files' ;;
        'config overrides|0') echo '@files' ;;
        'config set|0') echo '@files' ;;
        'config set|1') echo '@none' ;;
        'config set|2') echo '@none' ;;
        'counts|0') echo 'reset' ;;
    esac
}
# COMPREPLY: the words of $1 (@files: file names too, @none: nothing) that begin with $2.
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

_rangecfg() {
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
