// Command-line parsing: every mistake names the argument and what was expected.
#include "app/options.hpp"

#include <cerrno>
#include <cstdlib>
#include <cstring>

namespace ranged {

const char* usage_text() {
    return "usage: ranged [-c FILE] [--source URI | --left URI --right URI] [--jsonl PATH|-] [--fast] [--loop] [--frames N]\n"
           "              [--console] [--summary-json PATH]\n"
           "       ranged --check-config [-c FILE]   exit 0 if valid, else 2 with FILE:LINE: key: message lines\n"
           "       ranged --print-register-map       the Modbus map as JSON\n"
           "       ranged --print-fault-table        the fault codes and bits as JSON\n"
           "       ranged --print-config-schema      the configuration schema as JSON\n"
           "       ranged --list-cameras [--json]    the V4L2 and libcamera cameras here, with the URI for each\n"
           "       ranged --version\n"
           "\n"
           "  -c, --config FILE   configuration (default /etc/ranged/ranged.toml)\n"
           "  --source URI        camera source, overrides the config: v4l2:/dev/video0, libcamera:0,\n"
           "                      file:PATH (video or image glob), sbs:URI (side-by-side stereo)\n"
           "  --left/--right URI  the two stereo sources, overriding the config\n"
           "  --jsonl PATH|-      write one JSON record per frame to PATH or standard output\n"
           "  --fast              play files as fast as possible (same records as at the recorded rate)\n"
           "  --loop              play a file: source again from its start at its end (a soak test)\n"
           "  --frames N          stop after N frames\n"
           "  --console           print a human-readable line per frame on standard error\n"
           "  --summary-json PATH write at exit what the summary line says, as JSON (frames, times, counts, outputs)\n"
           "\n"
           "example: ranged -c examples/demo-mono.toml --source file:/tmp/approach/video.mkv --jsonl -\n";
}

bool parse_options(int argc, char** argv, Options& o, std::string& error) {
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        auto value = [&](std::string& out) {
            if (i + 1 >= argc || (argv[i + 1][0] == '-' && std::strlen(argv[i + 1]) > 1)) {
                error = a + ": expected a value after it";
                return false;
            }
            out = argv[++i];
            return true;
        };
        std::string v;
        if (a == "-c" || a == "--config") {
            if (!value(o.config_path)) return false;
            o.config_given = true;
        } else if (a == "--source") {
            if (!value(o.source)) return false;
        } else if (a == "--left") {
            if (!value(o.left)) return false;
        } else if (a == "--right") {
            if (!value(o.right)) return false;
        } else if (a == "--jsonl") {
            if (i + 1 < argc && std::strcmp(argv[i + 1], "-") == 0) {
                o.jsonl = "-";
                ++i;
            } else {
                if (!value(v)) return false;
                o.jsonl = v;
            }
        } else if (a == "--frames") {
            if (!value(v)) return false;
            char* end = nullptr;
            errno = 0;
            const long n = std::strtol(v.c_str(), &end, 10);
            if (errno != 0 || end == v.c_str() || *end != '\0' || n < 1) {
                error = "--frames: expected a whole number of at least 1, found \"" + v + "\"";
                return false;
            }
            o.frames = n;
        } else if (a == "--summary-json") {
            if (!value(v)) return false;
            o.summary_json = v;
        } else if (a == "--fast") {
            o.fast = true;
        } else if (a == "--loop") {
            o.loop = true;
        } else if (a == "--console") {
            o.console = true;
        } else if (a == "--check-config") {
            o.check_config = true;
        } else if (a == "--print-register-map") {
            o.print_register_map = true;
        } else if (a == "--print-fault-table") {
            o.print_fault_table = true;
        } else if (a == "--print-config-schema") {
            o.print_config_schema = true;
        } else if (a == "--list-cameras") {
            o.list_cameras = true;
        } else if (a == "--json") {
            o.json = true;
        } else if (a == "--version") {
            o.version = true;
        } else if (a == "-h" || a == "--help") {
            o.help = true;
        } else {
            error = "\"" + a + "\": unknown argument";
            return false;
        }
    }
    if (o.json && !o.list_cameras) {
        error = "--json: only with --list-cameras";
        return false;
    }
    if (!o.source.empty() && (!o.left.empty() || !o.right.empty())) {
        error = "--source excludes --left and --right";
        return false;
    }
    if (o.left.empty() != o.right.empty()) {
        error = o.left.empty() ? "--right needs --left" : "--left needs --right";
        return false;
    }
    return true;
}

}  // namespace ranged
