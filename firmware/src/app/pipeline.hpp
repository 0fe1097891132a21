// The daemon's run: a Session set up, the frame loop, a summary at the end.
#pragma once

#include "app/options.hpp"
#include "app/session.hpp"
#include "common/report.hpp"
#include "config/config.hpp"

namespace ranged {

// Checks what a config names (source URIs, calibration files, the state folder) without opening any device;
// `options` are the command line's, whose --source, --left and --right stand in for the config's.
std::vector<ConfigProblem> check_referenced_files(const Config& config, const Options& options);

// Every check of FILE that start-up makes: the config's own (load_config), then what it names. Problems name FILE.
LoadResult check_config_file(const std::string& file, const Options& options);

constexpr int kExitSourceFailed = 1;  // the source ended with an error (not at the end of a recording)
constexpr int kExitReload = -1;  // run_daemon's return: SIGHUP brought a valid new config; run again with it

// Runs until the source ends, --frames is reached or a stop signal arrives. Returns the exit code, or
// kExitReload with `reloaded` filled when SIGHUP brought a config that passed every check.
int run_daemon(const Config& config, const Options& options, Carry& carry, Config& reloaded);

// Signal handlers call these (they only set flags).
void request_stop();
void request_reload();

}  // namespace ranged
