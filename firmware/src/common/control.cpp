#include "common/control.hpp"

#include "common/text.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace ranged {

std::optional<std::string> zone_setting_problem(const ZoneSetting& s) {
    if (!std::isfinite(s.distance_m) || s.distance_m < kZoneSettingDistanceMinM || s.distance_m > kZoneSettingDistanceMaxM)
        return "distance_m " + shortest(s.distance_m) + " is outside " + shortest(kZoneSettingDistanceMinM) + " to " +
               shortest(kZoneSettingDistanceMaxM) + " m";
    if (!std::isfinite(s.hysteresis_m) || s.hysteresis_m < 0 || s.hysteresis_m > kZoneSettingHysteresisMaxM)
        return "hysteresis_m " + shortest(s.hysteresis_m) + " is outside 0 to " + shortest(kZoneSettingHysteresisMaxM) + " m";
    return std::nullopt;
}

namespace {
std::string point_text(const PointPx& p) { return "[" + shortest(p.x) + ", " + shortest(p.y) + "]"; }

std::optional<std::string> outside(const PointPx& p, int w, int h) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || p.x < 0 || p.y < 0 || p.x > w || p.y > h)
        return "point " + point_text(p) + " lies outside the " + size_text(w, h) + " image; x runs 0 to " +
               std::to_string(w) + ", y 0 to " + std::to_string(h);
    return std::nullopt;
}
}  // namespace

std::optional<std::string> camera_setting_problem(const CameraSetting& c) {
    if (c.empty()) return "expected exposure_us and/or gain";
    if (c.exposure_us && (*c.exposure_us < 1 || *c.exposure_us > 10000000))
        return "exposure_us " + std::to_string(*c.exposure_us) + " is outside 1 to 10000000";
    if (c.gain && (!std::isfinite(*c.gain) || *c.gain < 0 || *c.gain > 1000000))
        return "gain " + shortest(*c.gain) + " is outside 0 to 1000000";
    return std::nullopt;
}

std::string uri_with_camera_setting(const std::string& uri, const CameraSetting& c) {
    const size_t q = uri.find('?');
    std::string head = uri.substr(0, q), out;
    std::vector<std::string> keep;
    if (q != std::string::npos) {
        const std::string query = uri.substr(q + 1);
        size_t start = 0;
        while (start <= query.size()) {
            const size_t end = std::min(query.find('&', start), query.size());
            const std::string kv = query.substr(start, end - start);
            const std::string key = kv.substr(0, kv.find('='));
            if (!kv.empty() && !(key == "exposure_us" && c.exposure_us) && !(key == "gain" && c.gain)) keep.push_back(kv);
            start = end + 1;
        }
    }
    if (c.exposure_us) keep.push_back("exposure_us=" + std::to_string(*c.exposure_us));
    // A whole gain as a whole number (V4L2's option takes only those; %g would write 1e+06).
    if (c.gain) {
        char b[32];
        std::snprintf(b, sizeof b, *c.gain == std::floor(*c.gain) ? "%.0f" : "%g", *c.gain);
        keep.push_back(std::string("gain=") + b);
    }
    for (const auto& kv : keep) out += (out.empty() ? "?" : "&") + kv;
    return head + out;
}

std::optional<std::string> region_problem(const std::vector<PointPx>& region, int w, int h) {
    if (region.size() < 3 || region.size() > kRegionMaxPoints)
        return "a region needs 3 to " + std::to_string(kRegionMaxPoints) + " points, found " + std::to_string(region.size());
    double twice_area = 0;  // the shoelace formula, as OpenCV's contourArea
    for (size_t i = 0; i < region.size(); ++i) {
        if (auto why = outside(region[i], w, h)) return why;
        const PointPx& a = region[i];
        const PointPx& b = region[(i + 1) % region.size()];
        twice_area += a.x * b.y - b.x * a.y;
    }
    // A polygon whose points lie on one line, or that folds over itself to nothing, watches nothing.
    const double area = std::abs(twice_area) / 2;
    if (area < 16) return "the region encloses " + shortest(area) + " px²; at least 16 are needed";
    return std::nullopt;
}

std::optional<std::string> line_problem(const PointPx& from, const PointPx& to, int w, int h) {
    if (auto why = outside(from, w, h)) return "from_px: " + *why;
    if (auto why = outside(to, w, h)) return "to_px: " + *why;
    if (std::hypot(to.x - from.x, to.y - from.y) < 4)
        return "from_px " + point_text(from) + " and to_px " + point_text(to) + " are under 4 px apart";
    return std::nullopt;
}

std::optional<std::string> class_setting_problem(const ClassSetting& c) {
    if (c.name.empty() || c.name.size() > 64 || c.name.find_first_not_of("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_-") != std::string::npos)
        return "name: expected 1 to 64 letters, digits, '_' or '-'";
    const int top[3] = {179, 255, 255};
    const char* channel[3] = {"H", "S", "V"};
    for (int i = 0; i < 3; ++i) {
        if (c.hsv_min[i] < 0 || c.hsv_min[i] > top[i] || c.hsv_max[i] < 0 || c.hsv_max[i] > top[i])
            return std::string("hsv_min/hsv_max: ") + channel[i] + " runs 0 to " + std::to_string(top[i]);
        // A hue range may wrap through red (min above max); saturation and value may not.
        if (i > 0 && c.hsv_min[i] > c.hsv_max[i])
            return std::string("hsv_min/hsv_max: ") + channel[i] + " min " + std::to_string(c.hsv_min[i]) +
                   " is above max " + std::to_string(c.hsv_max[i]);
    }
    auto size_ok = [](double v) { return std::isfinite(v) && v >= 0.001 && v <= 100; };
    if (!size_ok(c.size_m)) return "size_m " + shortest(c.size_m) + " is outside 0.001 to 100 m";
    if (c.other_size_m && !size_ok(*c.other_size_m))
        return "other_size_m " + shortest(*c.other_size_m) + " is outside 0.001 to 100 m";
    if (c.shape != ObjectShape::Any && !c.other_size_m) return "shape rectangle or ellipse needs other_size_m";
    return std::nullopt;
}

ObjectClass apply_class_setting(const ClassSetting& s, std::optional<ObjectClass> base) {
    ObjectClass c = base.value_or(ObjectClass{});
    c.name = s.name;
    c.method = DetectMethod::Hsv;
    c.hsv_min = s.hsv_min;
    c.hsv_max = s.hsv_max;
    c.extra_ranges.clear();  // the proposal's one range replaces whatever ranges the class had
    c.size_m = s.size_m;
    c.other_size_m = s.other_size_m;
    c.shape = s.shape;
    if (!base) c.dimension = Dimension::Width;
    return c;
}

bool same_taught_keys(const ObjectClass& a, const ObjectClass& b) {
    return a.method == b.method && a.hsv_min == b.hsv_min && a.hsv_max == b.hsv_max &&
           a.extra_ranges == b.extra_ranges && a.size_m == b.size_m && a.other_size_m == b.other_size_m &&
           a.shape == b.shape;
}

}  // namespace ranged
