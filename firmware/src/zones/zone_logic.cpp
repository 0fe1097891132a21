// Zone decisions run on frame time, so a recording gives the same decisions at any playback speed.
#include "zones/zone_logic.hpp"

#include <algorithm>

#include <opencv2/imgproc.hpp>

#include "common/region.hpp"

namespace ranged {

ZoneReport ZoneLogic::update(std::optional<double> distance_m, bool intrusion, double time_s, bool ok) {
    const bool below = intrusion || (distance_m && *distance_m < c_.distance_m);
    const bool clear = !intrusion && (!distance_m || *distance_m > c_.distance_m + c_.hysteresis_m);
    if (below && below_frames_ == 0) below_since_s_ = time_s;
    below_frames_ = below ? below_frames_ + 1 : 0;
    above_frames_ = clear ? above_frames_ + 1 : 0;
    if (!alarm_ && below_frames_ >= c_.on_delay_frames && (time_s - below_since_s_) * 1000.0 >= c_.on_delay_ms - 1e-6) {
        alarm_ = true;
        alarm_since_s_ = time_s;
        if (c_.latch) latched_ = true;
    } else if (alarm_ && !latched_ && above_frames_ >= c_.on_delay_frames &&
               (time_s - alarm_since_s_) * 1000.0 >= c_.hold_ms) {
        alarm_ = false;
    }
    ZoneReport r;
    r.name = c_.name;
    r.stop = c_.kind == ZoneKind::Stop;
    r.alarm = alarm_;
    r.distance_m = distance_m;
    // Energized only when all is well: no alarm and no fault of any kind.
    r.output_on = ok && !alarm_;
    return r;
}

ZoneInput zone_input(const ZoneConfig& zone, const std::vector<ObjectReport>& objects) {
    ZoneInput in;
    for (const auto& o : objects) {
        if (!zone.objects.empty() &&
            std::find(zone.objects.begin(), zone.objects.end(), o.class_name) == zone.objects.end())
            continue;
        if (!box_in_region(zone.region_px, o.bbox)) continue;
        if (o.cut_off) in.intrusion = true;
        if (o.distance_m && (!in.distance_m || *o.distance_m < *in.distance_m)) in.distance_m = o.distance_m;
    }
    return in;
}

}  // namespace ranged
