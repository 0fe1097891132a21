// The daemon's run: open the source and outputs, run the frame loop, report a summary.
#pragma once

#include "app/options.hpp"
#include "config/config.hpp"

namespace ranged {

// Checks the files a config names (calibration, state folder) without opening any device.
std::vector<ConfigProblem> check_referenced_files(const Config& config);

// Runs until the source ends, --frames is reached or a stop signal arrives. Returns the exit code.
int run_daemon(const Config& config, const Options& options);

// Asks a running loop to stop (signal handlers call it).
void request_stop();

}  // namespace ranged
