// Zone decisions: threshold, release hysteresis, confirmation frames, hold time, latch, fail-safe output.
#pragma once

#include <optional>
#include <vector>

#include "common/report.hpp"
#include "config/config.hpp"

namespace ranged {

class ZoneLogic {
public:
    explicit ZoneLogic(const ZoneConfig& config) : c_(config) {}

    // One frame: `distance_m` is what the zone sees (nullopt: nothing in it); `intrusion` forces "below"
    // (an object cut off by the border may be nearer than it looks). `ok` is false on any fault.
    ZoneReport update(std::optional<double> distance_m, bool intrusion, double time_s, bool ok);
    void reset_latch() { latched_ = false; }
    // New threshold and hysteresis (a Modbus write): the decision state carries over.
    void set_thresholds(double distance_m, double hysteresis_m) {
        c_.distance_m = distance_m;
        c_.hysteresis_m = hysteresis_m;
    }
    // A new region (drawn on the web page): the decision state carries over.
    void set_region(std::vector<PointPx> region_px) { c_.region_px = std::move(region_px); }
    const ZoneConfig& config() const { return c_; }

private:
    ZoneConfig c_;
    bool alarm_ = false;
    bool latched_ = false;
    int below_frames_ = 0;
    double below_since_s_ = 0;
    int above_frames_ = 0;
    double alarm_since_s_ = 0;
};

// Which distance a zone sees this frame from the objects (class filter, region), and whether a cut-off
// object may be inside it.
struct ZoneInput {
    std::optional<double> distance_m;
    bool intrusion = false;
};
ZoneInput zone_input(const ZoneConfig& zone, const std::vector<ObjectReport>& objects);

}  // namespace ranged
