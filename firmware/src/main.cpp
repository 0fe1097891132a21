// ranged: camera proximity sensor daemon. Parses the command line, loads the config, runs the frame loop.
#include <csignal>
#include <cstdio>
#include <iostream>

#include <nlohmann/json.hpp>

#include "app/options.hpp"
#include "app/pipeline.hpp"
#include "app/propose_class.hpp"
#include "capture/camera_list.hpp"
#include "common/faults.hpp"
#include "common/log.hpp"
#include "config/config.hpp"
#include "io/register_map.hpp"

namespace {
extern "C" void on_stop_signal(int) { ranged::request_stop(); }
extern "C" void on_reload_signal(int) { ranged::request_reload(); }
}  // namespace

int main(int argc, char** argv) {
    using namespace ranged;
    Options opt;
    std::string error;
    if (!parse_options(argc, argv, opt, error)) {
        std::fprintf(stderr, "ranged: %s\n%s", error.c_str(), usage_text());
        return 2;
    }
    if (opt.help) {
        std::fputs(usage_text(), stdout);
        return 0;
    }
    if (opt.version) {
        std::printf("ranged %s\n", RANGED_VERSION);
        return 0;
    }
    if (opt.print_register_map) {
        std::printf("%s\n", register_map_json().c_str());
        return 0;
    }
    if (opt.print_config_schema) {
        std::printf("%s", config_schema_json());
        return 0;
    }
    if (opt.list_cameras) {
        try {
            const nlohmann::ordered_json list = list_cameras();
            if (opt.json) std::printf("%s\n", list.dump(2).c_str());
            else std::fputs(format_camera_list(list).c_str(), stdout);
        } catch (const std::exception& e) {
            std::fprintf(stderr, "ranged: --list-cameras: %s\n", e.what());
            return 1;
        }
        return 0;
    }
    if (opt.propose_image) return run_propose_class(opt, argc, argv);
    if (opt.print_fault_table) {
        nlohmann::ordered_json j = nlohmann::ordered_json::array();
        for (const auto& f : kFaultTable) j.push_back({{"bit", static_cast<int>(f.fault)}, {"code", f.code}, {"meaning", f.meaning}});
        std::printf("%s\n", j.dump(2).c_str());
        return 0;
    }

    // One verdict: --check-config, start-up and SIGHUP make the same checks (check_config_file).
    const LoadResult loaded = check_config_file(opt.config_path, opt);
    if (opt.check_config) {
        for (const auto& p : loaded.problems) std::printf("%s\n", p.format().c_str());
        if (!loaded.ok()) return 2;
        std::printf("%s: ok\n", opt.config_path.c_str());
        return 0;
    }
    // Config errors are found at start-up: refuse to run with a config that has any. Warnings are what the
    // daemon runs with as a fault (a calibration not made yet, a camera not there now) or likely mistakes.
    for (const auto& p : loaded.problems) std::fprintf(stderr, "%s\n", p.format().c_str());
    if (!loaded.ok()) return 2;

    std::signal(SIGTERM, on_stop_signal);
    std::signal(SIGINT, on_stop_signal);
    std::signal(SIGPIPE, SIG_IGN);  // a closed reader is a failed sink, not a dead daemon
    std::signal(SIGXFSZ, SIG_IGN);  // so is a file past a size limit (LimitFSIZE=, ulimit -f): EFBIG, not death
    std::signal(SIGHUP, on_reload_signal);
    try {
        Carry carry;
        Config current = loaded.config;
        for (;;) {
            Config next;
            const int rc = run_daemon(current, opt, carry, next);
            if (rc != kExitReload) return rc;
            current = next;
        }
    } catch (const std::exception& e) {
        log::error(std::string("unexpected: ") + e.what());
        return 1;
    }
}
