#include "app/run_summary.hpp"

#include <cstdio>
#include <sstream>

#include <nlohmann/json.hpp>

#include "common/stats.hpp"
#include "common/text.hpp"

namespace ranged {

void RunSummary::add(const Report& r, double total_ms) {
    ++processed_;
    total_ms_.add(total_ms);
    for (const auto& s : r.stages) stage_ms_[s.name].add(s.ms);
    lines_ = r.lines;
}

std::string RunSummary::line(const Outcome& o) const {
    std::ostringstream os;
    os << "summary: " << processed_ << " frames processed in " << fixed(o.wall_s, 2) << " s ("
       << fixed(o.wall_s > 0 ? static_cast<double>(processed_) / o.wall_s : 0, 1) << " fps), " << o.corrupt
       << " corrupt frames skipped, " << o.dropped << " dropped by the newest-frame policy (" << o.driver_drops
       << " more in the driver), " << o.frames_with_objects << " frames with objects; processing median "
       << fixed(total_ms_.percentile(0.5), 2) << " ms, p99 " << fixed(total_ms_.percentile(0.99), 2) << " ms";
    for (const auto& l : lines_) os << "; line " << l.name << " in " << l.in << " out " << l.out;
    for (const auto& [name, st] : o.outputs) {
        os << "; " << name << " " << st.written << " written";
        if (st.dropped) os << ", " << st.dropped << " dropped";
        if (st.failed) os << ", FAILED";
    }
    if (!o.source_failure.empty()) os << "; source FAILED: " << o.source_failure;
    return os.str();
}

std::string RunSummary::json(const Outcome& o) const {
    nlohmann::ordered_json j;
    j["frames_processed"] = processed_;
    j["wall_s"] = o.wall_s;
    j["frames_corrupt"] = o.corrupt;
    j["frames_dropped"] = o.dropped;
    j["frames_dropped_in_driver"] = o.driver_drops;
    j["frames_with_objects"] = o.frames_with_objects;
    j["processing_ms"] = {{"median", total_ms_.percentile(0.5)}, {"p99", total_ms_.percentile(0.99)},
                          {"mean", total_ms_.mean()}};
    nlohmann::ordered_json stages = nlohmann::ordered_json::object();
    for (const auto& [name, h] : stage_ms_) stages[name] = {{"median_ms", h.percentile(0.5)}, {"p99_ms", h.percentile(0.99)}};
    j["stages"] = stages;
    nlohmann::ordered_json lines = nlohmann::ordered_json::array();
    for (const auto& l : lines_) lines.push_back({{"name", l.name}, {"in", l.in}, {"out", l.out}});
    j["lines"] = lines;
    nlohmann::ordered_json outs = nlohmann::ordered_json::array();
    for (const auto& [name, st] : o.outputs)
        outs.push_back({{"name", name}, {"written", st.written}, {"dropped", st.dropped}, {"failed", st.failed}});
    j["outputs"] = outs;
    j["source_failed"] = !o.source_failure.empty();
    if (!o.source_failure.empty()) j["source_failure"] = o.source_failure;
    return j.dump(2) + "\n";
}

}  // namespace ranged
