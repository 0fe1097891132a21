// The checks of what a config names (calibration files, the stereo minimum range, the state folder), shared by
// --check-config, start-up and SIGHUP.
#include <algorithm>
#include <cmath>
#include <filesystem>

#include "app/pipeline.hpp"
#include "common/text.hpp"
#include "vision/calibration.hpp"
#include "vision/stereo_calibration.hpp"

namespace ranged {

std::vector<ConfigProblem> check_referenced_files(const Config& c) {
    std::vector<ConfigProblem> out;
    if (c.camera && !c.camera->calibration.empty()) {
        MonoCalibration cal;
        std::string err;
        if (!load_mono_calibration(c.camera->calibration, cal, err)) out.push_back({c.file, c.line_of("camera.calibration"), "camera.calibration", err, true});
    }
    if (c.stereo && !c.stereo->calibration.empty()) {
        StereoCalibration sc;
        std::string err;
        if (!load_stereo_calibration(c.stereo->calibration, sc, err)) {
            out.push_back({c.file, c.line_of("stereo.calibration"), "stereo.calibration", err, true});
        } else {
            // Nothing nearer than f * B / (min_disparity + num_disparities) can be matched: such a zone
            // would never see what it guards.
            const double min_m = sc.focal_px() * std::abs(sc.baseline_m()) /
                                 std::max(1, c.stereo->min_disparity + c.stereo->num_disparities);
            for (const auto& z : c.zones) {
                if (z.source != ZoneSource::Stereo || z.distance_m >= min_m) continue;
                const std::string key = "zone." + z.name + ".distance_m";
                out.push_back({c.file, c.line_of(key), key,
                               fixed(z.distance_m, 3) + " m is nearer than the matcher's minimum range " + fixed(min_m, 3) +
                                   " m (f*B / (min_disparity + num_disparities)); raise num_disparities or the distance"});
            }
        }
    }
    if (!c.state.path.empty()) {
        std::error_code ec;
        if (std::filesystem::exists(c.state.path, ec) && !std::filesystem::is_directory(c.state.path, ec))
            out.push_back({c.file, c.line_of("state.path"), "state.path", c.state.path + ": exists and is not a folder"});
    }
    return out;
}

}  // namespace ranged
