// The command line (ranged --help; the README lists it): every option and what it expects.
#pragma once

#include <array>
#include <optional>
#include <string>

namespace ranged {

struct Options {
    std::string config_path = "/etc/ranged/ranged.toml";
    bool config_given = false;
    std::string source, left, right;
    std::optional<std::string> jsonl;
    std::optional<std::string> summary_json;  // the run's summary as JSON, written at exit
    bool fast = false;
    bool loop = false;  // a file: source starts again at its end (soak tests, demos)
    std::optional<long> frames;
    bool console = false;
    bool check_config = false;
    bool print_register_map = false;
    bool print_fault_table = false;
    bool print_config_schema = false;
    bool list_cameras = false;
    bool json = false;  // --list-cameras --json, --propose-class --json
    // --propose-class IMAGE --box X,Y,W,H --size-m L [--other-size-m H] [--name NAME]
    std::optional<std::string> propose_image;
    std::optional<std::array<int, 4>> box;
    std::optional<double> size_m, other_size_m;
    std::optional<std::string> class_name;
    bool version = false;
    bool help = false;
};

// Parses argv; false with a message naming the argument when it is wrong.
bool parse_options(int argc, char** argv, Options& out, std::string& error);
const char* usage_text();

}  // namespace ranged
