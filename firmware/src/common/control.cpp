#include "common/control.hpp"

#include <cmath>
#include <cstdio>

namespace ranged {

namespace {
std::string metres(double v) {
    char b[32];
    std::snprintf(b, sizeof b, "%g", v);
    return b;
}
}  // namespace

std::optional<std::string> zone_setting_problem(const ZoneSetting& s) {
    if (!std::isfinite(s.distance_m) || s.distance_m < kZoneSettingDistanceMinM || s.distance_m > kZoneSettingDistanceMaxM)
        return "distance_m " + metres(s.distance_m) + " is outside " + metres(kZoneSettingDistanceMinM) + " to " +
               metres(kZoneSettingDistanceMaxM) + " m";
    if (!std::isfinite(s.hysteresis_m) || s.hysteresis_m < 0 || s.hysteresis_m > kZoneSettingHysteresisMaxM)
        return "hysteresis_m " + metres(s.hysteresis_m) + " is outside 0 to " + metres(kZoneSettingHysteresisMaxM) + " m";
    return std::nullopt;
}

}  // namespace ranged
