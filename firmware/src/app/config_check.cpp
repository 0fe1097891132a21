// The checks of what a config names (source URIs, calibration files, the stereo minimum range, the state
// folder), shared by --check-config, start-up and SIGHUP so that all three give one verdict. What start-up runs
// with as a fault (a calibration not made yet, a camera not there now) is a warning with the next step.
#include <algorithm>
#include <cmath>
#include <filesystem>

#include "app/pipeline.hpp"
#include "capture/source_check.hpp"
#include "common/text.hpp"
#include "vision/calibration.hpp"
#include "vision/stereo_calibration.hpp"

namespace ranged {

namespace {

std::string size_text(const cv::Size& s) { return std::to_string(s.width) + "x" + std::to_string(s.height); }

struct Checks {
    const Config& c;
    std::vector<ConfigProblem> out;

    void error(const std::string& key, const std::string& message, bool in_file = false) {
        out.push_back({c.file, c.line_of(key), key, message, in_file});
    }
    void warning(const std::string& key, const std::string& message) {
        out.push_back({c.file, c.line_of(key), key, message, false, true});
    }

    // The size one view is asked for, when the URI gives one.
    std::optional<cv::Size> source(const std::string& key, const std::string& uri) {
        if (uri.empty()) return std::nullopt;
        const SourceCheck s = check_source_uri(uri);
        if (!s.error.empty()) error(key, s.error);
        else if (!s.not_present.empty())
            warning(key, s.not_present + "; the daemon starts with fault camera_lost (outputs off) and opens it when it "
                                         "appears; check the cable, and name it by /dev/v4l/by-id/ (ls -l /dev/v4l/by-id)");
        return s.view_px;
    }

    // A calibration missing is a step not done yet: a warning (start-up runs with fault no_calibration).
    bool calibration_missing(const std::string& key, const std::string& path, const char* next_step) {
        std::error_code ec;
        if (std::filesystem::exists(path, ec)) return false;
        warning(key, path + ": calibration file not made yet; the daemon starts with fault no_calibration (outputs "
                            "off) until it exists: " + next_step);
        return true;
    }

    // Every point of a region or line inside the image (its edges included): a zone partly off the image never
    // sees that part, a line off it never counts, and the user finds out only from the outputs.
    void inside(const std::string& key, const std::vector<PointPx>& points, cv::Size image, const std::string& whose) {
        for (const auto& p : points)
            if (p.x < 0 || p.y < 0 || p.x > image.width || p.y > image.height) {
                error(key, "point [" + fixed(p.x, 0) + ", " + fixed(p.y, 0) + "] lies outside the " + size_text(image) +
                               " image (" + whose + "); x runs 0 to " + std::to_string(image.width) + ", y 0 to " +
                               std::to_string(image.height));
                return;
            }
    }

    void size_matches(const std::string& key, const std::string& path, cv::Size calibrated, const std::string& source_key,
                      const std::optional<cv::Size>& asked) {
        if (asked && *asked != calibrated)
            error(key, path + ": calibrated for " + size_text(calibrated) + " but " + source_key + " asks for " +
                           size_text(*asked) + "; calibrate at that size or change the URI's width and height", true);
    }
};

}  // namespace

std::vector<ConfigProblem> check_referenced_files(const Config& config, const Options& opt) {
    // The command line's sources are the ones opened; the config's are not checked then.
    Config c = config;
    if (c.camera && !opt.source.empty()) c.camera->source = opt.source;
    if (c.stereo && !opt.source.empty()) c.stereo->source = opt.source, c.stereo->left.clear(), c.stereo->right.clear();
    if (c.stereo && opt.source.empty() && (!opt.left.empty() || !opt.right.empty())) {
        c.stereo->source.clear();
        if (!opt.left.empty()) c.stereo->left = opt.left;
        if (!opt.right.empty()) c.stereo->right = opt.right;
    }
    Checks k{c, {}};
    std::optional<cv::Size> mono_px, stereo_px;
    std::string mono_whose, stereo_whose;
    if (c.camera) {
        const auto asked = k.source("camera.source", c.camera->source);
        if (asked) mono_px = asked, mono_whose = "camera.source asks for it";
        if (!c.camera->calibration.empty() &&
            !k.calibration_missing("camera.calibration", c.camera->calibration,
                                   "run `rangecfg calibrate mono` or `rangecfg focal`")) {
            MonoCalibration cal;
            std::string err;
            if (!load_mono_calibration(c.camera->calibration, cal, err)) k.error("camera.calibration", err, true);
            else {
                k.size_matches("camera.calibration", c.camera->calibration, cal.image_size, "camera.source", asked);
                mono_px = cal.image_size, mono_whose = "the size camera.calibration is for";
            }
        }
    }
    if (c.stereo) {
        auto asked = k.source("stereo.source", c.stereo->source);
        const auto left = k.source("stereo.left", c.stereo->left);
        const auto right = k.source("stereo.right", c.stereo->right);
        if (!asked) asked = left ? left : right;
        if (asked) stereo_px = asked, stereo_whose = "the stereo source asks for it";
        if (!c.stereo->calibration.empty() &&
            !k.calibration_missing("stereo.calibration", c.stereo->calibration, "run `rangecfg calibrate stereo`")) {
            StereoCalibration sc;
            std::string err;
            if (!load_stereo_calibration(c.stereo->calibration, sc, err)) {
                k.error("stereo.calibration", err, true);
            } else {
                k.size_matches("stereo.calibration", c.stereo->calibration, sc.image_size,
                               c.stereo->source.empty() ? "stereo.left" : "stereo.source", asked);
                stereo_px = sc.image_size, stereo_whose = "the size stereo.calibration is for";
                // Nothing nearer than f * B / (min_disparity + num_disparities) can be matched: such a zone
                // would never see what it guards.
                const double min_m = sc.focal_px() * std::abs(sc.baseline_m()) /
                                     std::max(1, c.stereo->min_disparity + c.stereo->num_disparities);
                for (const auto& z : c.zones) {
                    if (z.source != ZoneSource::Stereo || z.distance_m >= min_m) continue;
                    k.error("zone." + z.name + ".distance_m",
                            fixed(z.distance_m, 3) + " m is nearer than the matcher's minimum range " + fixed(min_m, 3) +
                                " m (f*B / (min_disparity + num_disparities)); raise num_disparities or the distance");
                }
                // Nor ranged an object class that is only wanted nearer than that.
                for (const auto& o : c.objects) {
                    if (!o.max_distance_m || *o.max_distance_m > min_m) continue;
                    k.error("object." + o.name + ".max_distance_m",
                            fixed(*o.max_distance_m, 3) + " m is not beyond the matcher's minimum range " +
                                fixed(min_m, 3) + " m: the class could never be ranged; raise num_disparities or it");
                }
            }
        }
    }
    // Regions and lines against the image size where it is known now: the calibration's (a frame of another size
    // is refused), else the size the camera URI asks for.
    if (mono_px || stereo_px) {
        const auto& camera_px = mono_px ? mono_px : stereo_px;
        const std::string camera_whose = mono_px ? mono_whose : stereo_whose;
        for (const auto& z : c.zones) {
            const bool stereo = z.source == ZoneSource::Stereo;
            const auto& px = stereo ? stereo_px : camera_px;
            if (px) k.inside("zone." + z.name + ".region_px", z.region_px, *px, stereo ? stereo_whose : camera_whose);
        }
        if (camera_px) {
            for (const auto& o : c.objects) k.inside("object." + o.name + ".region_px", o.region_px, *camera_px, camera_whose);
            for (const auto& l : c.lines) {
                k.inside("line." + l.name + ".from_px", {l.from_px}, *camera_px, camera_whose);
                k.inside("line." + l.name + ".to_px", {l.to_px}, *camera_px, camera_whose);
            }
        }
    }
    if (c.gpio) {
        // A chip named by path or as gpiochipN must be there: start-up cannot drive outputs without it. (A chip
        // named by its label is looked up by libgpiod at start.)
        const std::string& chip = c.gpio->chip;
        const bool numbered = chip.rfind("gpiochip", 0) == 0 && chip.size() > 8 &&
                              chip.find_first_not_of("0123456789", 8) == std::string::npos;
        const std::string node = chip.rfind('/', 0) == 0 ? chip : numbered ? "/dev/" + chip : "";
        std::error_code ec;
        if (!node.empty() && !std::filesystem::exists(node, ec))
            k.error("outputs.gpio.chip", "\"" + chip + "\": no such GPIO chip on this machine (" + node +
                                             "); gpiodetect lists the chips");
    }
    if (c.serial) {
        std::error_code ec;
        if (!std::filesystem::exists(c.serial->device, ec))
            k.error("outputs.serial.device", c.serial->device + ": no such serial device on this machine (ls -l "
                                                                "/dev/serial/by-id lists USB adapters by name)");
    }
    if (!c.state.path.empty()) {
        std::error_code ec;
        if (std::filesystem::exists(c.state.path, ec) && !std::filesystem::is_directory(c.state.path, ec))
            k.error("state.path", c.state.path + ": exists and is not a folder");
    }
    return k.out;
}

LoadResult check_config_file(const std::string& file, const Options& options) {
    LoadResult loaded = load_config(file);
    if (loaded.ok()) {
        for (auto& p : check_referenced_files(loaded.config, options)) {
            p.file = file;
            loaded.problems.push_back(p);
        }
    }
    // By line, as rangecfg config check prints them.
    std::stable_sort(loaded.problems.begin(), loaded.problems.end(),
                     [](const ConfigProblem& a, const ConfigProblem& b) { return a.line < b.line; });
    return loaded;
}

}  // namespace ranged
