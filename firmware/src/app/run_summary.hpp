// What a run did, for the summary log line and `--summary-json` (the contract scripts and tests read).
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "common/report.hpp"
#include "common/stats.hpp"
#include "io/sink.hpp"

namespace ranged {

class RunSummary {
public:
    // One processed frame: its report and the whole time it took (processing and outputs).
    void add(const Report& report, double total_ms);

    struct Outcome {
        double wall_s = 0;
        uint64_t corrupt = 0;        // frames the source could not decode
        uint64_t dropped = 0;        // skipped by the newest-frame policy
        uint64_t driver_drops = 0;   // skipped in the driver (a live camera)
        uint64_t frames_with_objects = 0;
        std::string source_failure;  // why the source ended with an error (empty: it did not)
        std::vector<std::pair<std::string, SinkStats>> outputs;
    };
    std::string line(const Outcome& o) const;
    std::string json(const Outcome& o) const;

private:
    uint64_t processed_ = 0;
    // Bounded: a daemon runs for months (every frame's time kept grew RSS by 50 MB per million frames).
    DurationHistogram total_ms_;
    std::map<std::string, DurationHistogram> stage_ms_;
    std::vector<LineReport> lines_;
};

}  // namespace ranged
