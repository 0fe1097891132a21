// Stereo ranging: rectify with maps built once, block-match only the band the zones and objects need,
// object depth from its mask's valid disparities, zone depth from the nearest min_area_px pixels.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <opencv2/calib3d.hpp>

#include "common/report.hpp"
#include "config/config.hpp"
#include "vision/mono_ranger.hpp"
#include "vision/stereo_calibration.hpp"

namespace ranged {

struct StereoResult {
    std::vector<ObjectReport> objects;              // nearest first
    std::vector<std::optional<double>> zone_depth_m;  // per config zone; stereo zones only
    bool low_valid_disparity = false;
    std::string not_visible;  // MonoRanger::not_visible of the object classes on the left image
    double rectify_ms = 0, match_ms = 0, measure_ms = 0;
    cv::Rect band;  // the matched region of the rectified image
};

class StereoRanger {
public:
    StereoRanger(const StereoConfig& config, StereoCalibration calibration, std::vector<ObjectClass> classes,
                 std::vector<ZoneConfig> zones);
    StereoResult process(const cv::Mat& left_bgr, const cv::Mat& right_bgr);
    // f * B / (min_disparity + num_disparities): nothing nearer can be matched.
    double min_range_m() const;
    const StereoCalibration& calibration() const { return cal_; }
    double depth_m(double disparity_px) const { return focal_px_ * baseline_m_ / disparity_px; }
    // Full-frame matching of a rectified pair (the benchmark's baseline and the Middlebury runs).
    cv::Mat match_full(const cv::Mat& left_grey, const cv::Mat& right_grey) const;
    static cv::Ptr<cv::StereoMatcher> make_matcher(const StereoConfig& c);

private:
    StereoConfig config_;
    StereoCalibration cal_;
    std::vector<ObjectClass> classes_;
    std::vector<ZoneConfig> zones_;
    cv::Mat map1x_, map1y_, map2x_, map2y_;
    // A box of the raw left image carried into rectified coordinates (the box around its moved outline).
    cv::Rect to_rectified(const cv::Rect& raw) const;
    // The raw pixels a rectification map reads to fill the crop (clipped to the image; empty if none).
    cv::Rect sampled_rect(const cv::Mat& map_xy, const cv::Rect& crop) const;
    cv::Mat left_grey_, right_grey_;
    cv::Rect sampled_for_, left_sampled_, right_sampled_;  // the last crop and what it samples
    cv::Ptr<cv::StereoMatcher> matcher_;
    MonoRanger detector_;
    double focal_px_, baseline_m_;
};

// The depth of a zone: the disparity d such that at least min_area valid pixels are at d or nearer.
std::optional<double> nearest_disparity(std::vector<float>& valid, int min_area);

}  // namespace ranged
