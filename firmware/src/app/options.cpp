// Command-line parsing: every mistake names the argument and what was expected.
#include "app/options.hpp"

#include <algorithm>
#include <cctype>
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
           "       ranged --propose-class IMAGE --box X,Y,W,H --size-m L [--other-size-m H] [--name NAME] [--json]\n"
           "                                         a colour class for the object in the box, as TOML, and what it detects\n"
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
           "  --box X,Y,W,H       --propose-class: the box around the object, pixels (left, top, width, height)\n"
           "  --size-m L          --propose-class: the object's size in metres (its width); --other-size-m: its height\n"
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
        } else if (a == "--propose-class") {
            if (!value(v)) return false;
            o.propose_image = v;
        } else if (a == "--box") {
            if (!value(v)) return false;
            // Four whole numbers, each at most 100000 (no image is larger; a box's corner stays in int's range).
            std::array<int, 4> b{};
            const char* p = v.c_str();
            bool ok = true;
            for (size_t k = 0; k < 4 && ok; ++k) {
                char* end = nullptr;
                errno = 0;
                const long n = std::strtol(p, &end, 10);
                ok = end != p && errno == 0 && n >= (k < 2 ? 0 : 1) && n <= 100000 && *end == (k < 3 ? ',' : '\0');
                b[k] = static_cast<int>(n);
                p = end + 1;
            }
            if (!ok) {
                error = "--box: expected X,Y,W,H in whole pixels (X and Y 0 to 100000, W and H 1 to 100000), found \"" +
                        v + "\"";
                return false;
            }
            o.box = b;
        } else if (a == "--size-m" || a == "--other-size-m") {
            // A negative number is a wrong size, not the next option.
            if (i + 1 < argc && argv[i + 1][0] == '-' && std::isdigit(static_cast<unsigned char>(argv[i + 1][1])))
                v = argv[++i];
            else if (!value(v))
                return false;
            char* end = nullptr;
            errno = 0;
            const double x = std::strtod(v.c_str(), &end);
            if (errno != 0 || end == v.c_str() || *end != '\0' || !(x > 0) || x > 100) {
                error = a + ": expected a size in metres above 0 and at most 100, found \"" + v + "\"";
                return false;
            }
            (a == "--size-m" ? o.size_m : o.other_size_m) = x;
        } else if (a == "--name") {
            if (!value(v)) return false;
            const bool ok = !v.empty() && v.size() <= 32 && std::all_of(v.begin(), v.end(), [](unsigned char ch) {
                return std::isalnum(ch) || ch == '_' || ch == '-';
            });
            if (!ok) {
                error = "--name: expected 1 to 32 letters, digits, '_' or '-', found \"" + v + "\"";
                return false;
            }
            o.class_name = v;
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
    if (o.json && !o.list_cameras && !o.propose_image) {
        error = "--json: only with --list-cameras or --propose-class";
        return false;
    }
    if (o.propose_image && (!o.box || !o.size_m)) {
        error = std::string("--propose-class: expected ") + (!o.box ? "--box X,Y,W,H" : "--size-m L") + " with it";
        return false;
    }
    if (!o.propose_image && (o.box || o.size_m || o.other_size_m || o.class_name)) {
        error = std::string(o.box ? "--box" : o.size_m ? "--size-m" : o.other_size_m ? "--other-size-m" : "--name") +
                ": only with --propose-class";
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
