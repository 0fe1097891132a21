// Stereo ranging: rectify with maps built once, block-match only the regions the zones and objects need and
// only the depths their outputs need, coarse (half resolution, the whole configured range) where a zone's
// decision allows, refined at full resolution over a narrow window where precision is needed.
#pragma once

#include <map>
#include <optional>
#include <string>
#include <tuple>
#include <vector>

#include <opencv2/calib3d.hpp>

#include "common/report.hpp"
#include "config/config.hpp"
#include "vision/mono_ranger.hpp"
#include "vision/stereo_calibration.hpp"

namespace ranged {

// Disparities a pass searches, in the pixels of its resolution (scale 1 full, 2 half).
struct SearchWindow {
    int scale = 1;
    int min_disparity = 0;
    int num_disparities = 16;  // a multiple of 16 (OpenCV's matchers)
    int block_size = 15;
    // The full-resolution disparities [lo, hi) the window covers.
    int lo_px() const { return scale * min_disparity; }
    int hi_px() const { return scale * (min_disparity + num_disparities); }
};

// How one stereo zone is matched.
struct ZonePlan {
    size_t zone = 0;       // index into the config's zones
    cv::Rect rect;         // the region's bounding box (rectified, full resolution)
    SearchWindow coarse;   // every frame, the whole configured range
    bool refine = false;   // coarse at half resolution: refined at full resolution near the thresholds
    double refine_near_m = 0, refine_far_m = 0;  // a coarse depth within [near, far] is refined
    SearchWindow fine;     // full resolution, the disparities of [near, far] (when refine)
    double half_error_m = 0;  // the half-resolution pass's depth error at the release distance (a quarter pixel)
};

struct StereoResult {
    std::vector<ObjectReport> objects;              // nearest first
    std::vector<std::optional<double>> zone_depth_m;  // per config zone; stereo zones only
    bool low_valid_disparity = false;
    std::string not_visible;  // MonoRanger::not_visible of the object classes on the left image
    double detect_ms = 0, rectify_ms = 0, match_ms = 0, measure_ms = 0;
    int refined_zones = 0;        // zones whose coarse depth was near a threshold and matched again at full res
    long pixel_disparities = 0;   // the matchers' work this frame: pixels x disparities, over every pass
};

class StereoRanger {
public:
    StereoRanger(const StereoConfig& config, StereoCalibration calibration, std::vector<ObjectClass> classes,
                 std::vector<ZoneConfig> zones);
    StereoResult process(const cv::Mat& left_bgr, const cv::Mat& right_bgr);
    // A zone's thresholds changed at run time (Modbus, the page): its refinement band follows them.
    void set_zone_thresholds(size_t zone, double distance_m, double hysteresis_m);
    // f * B / (min_disparity + num_disparities): nothing nearer can be matched.
    double min_range_m() const;
    const StereoCalibration& calibration() const { return cal_; }
    double depth_m(double disparity_px) const { return focal_px_ * baseline_m_ / disparity_px; }
    // Full-frame matching of a rectified pair (the benchmark's baseline and the Middlebury runs).
    cv::Mat match_full(const cv::Mat& left_grey, const cv::Mat& right_grey) const;
    static cv::Ptr<cv::StereoMatcher> make_matcher(const StereoConfig& c);
    // What each region searches, one line each, for the start-up log.
    std::vector<std::string> describe_plan() const;
    const std::vector<ZonePlan>& plans() const { return plans_; }

private:
    StereoConfig config_;
    StereoCalibration cal_;
    std::vector<ObjectClass> classes_;
    std::vector<ZoneConfig> zones_;
    std::vector<ZonePlan> plans_;
    // Rectification maps (fixed point: integer source pixel and interpolation table) per eye and scale: [0]
    // full resolution, [1] half (from the raw image averaged 2x2).
    struct Maps {
        cv::Mat xy, table;
        // The map's x grows along its rows and its y down its columns (checked at start, see sampled_rect()).
        bool monotone = false;
    };
    Maps maps_[2][2];  // [eye: 0 left, 1 right][scale - 1]
    cv::Mat grey_[2][2];  // raw grey per eye and scale, filled where a pass samples it this frame
    std::vector<cv::Rect> greyed_[2][2];  // what this frame has filled
    cv::Mat raw_mask_;    // an object's class mask on the raw left image (zero outside its box)
    // A box of the raw left image carried into rectified coordinates (the box around its moved outline).
    cv::Rect to_rectified(const cv::Rect& raw) const;
    // The raw pixels a rectification map reads to fill the crop (clipped to the image; empty if none).
    static cv::Rect sampled_rect(const Maps& maps, const cv::Rect& crop, cv::Size raw);
    // The rectified grey crop of one eye at one scale, greying (and averaging) only the raw pixels it samples.
    cv::Mat rectified(const cv::Mat& raw_bgr, int eye, int scale, const cv::Rect& crop);
    // The window of one zone's passes from its thresholds.
    void plan_zone(ZonePlan& p) const;
    SearchWindow full_window() const;
    // A disparity map of the rectified region `rect` (full-resolution coordinates) over `w`, on
    // config_.threads threads. The right view is taken shifted by the window's minimum, so the matcher
    // searches [0, num) and reaches num pixels, not min + num. `origin` gets the full-resolution position of
    // the map's pixel (0, 0); read it with disparity_at().
    cv::Mat match(const cv::Mat& left_bgr, const cv::Mat& right_bgr, const cv::Rect& rect, const SearchWindow& w,
                  cv::Point& origin, long& work);
    cv::Ptr<cv::StereoMatcher> matcher_for(int band, const SearchWindow& w);
    cv::Ptr<cv::StereoMatcher> matcher_;
    double rectify_ms_ = 0, match_ms_ = 0;  // this frame's, over its passes
    std::map<std::tuple<int, int, int>, cv::Ptr<cv::StereoMatcher>> band_matchers_;  // (band, block, scale)
    MonoRanger detector_;
    double focal_px_, baseline_m_;
};

// The depth of a zone: the disparity d such that at least min_area valid pixels are at d or nearer.
std::optional<double> nearest_disparity(std::vector<float>& valid, int min_area);

}  // namespace ranged
