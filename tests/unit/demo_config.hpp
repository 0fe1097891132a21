// The unit tests' one mono config: the demo object class (host/rangecfg/demo_object.py's RED_BOX, a 0.20 m
// red box) with focal_px 600 and a stop zone at 0.80 m. Line numbers are part of it: the stop zone's
// distance_m is on line 15.
#pragma once

#include <string>

namespace ranged::unit {

inline std::string demo_mono_config(const std::string& source) {
    return R"(
[camera]
source = ")" + source + R"("
focal_px = 600.0

[[object]]
name = "red_box"
hsv_min = [170, 120, 50]
hsv_max = [10, 255, 255]
size_m = 0.20

[[zone]]
name = "stop"
kind = "stop"
distance_m = 0.80
)";
}

}  // namespace ranged::unit
