// The stereo depth of the whole frame in false colour, for the web page's depth toggle. It has its own
// rectification maps and matcher (half resolution), so the view's encoder thread runs it and the frame loop's
// ranging, which matches only where its zones and objects need it, is never touched by the web.
#pragma once

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include "config/config.hpp"
#include "vision/stereo_calibration.hpp"

namespace ranged {

class DepthView {
public:
    // `far_m`: the depth shown blue (farther is blue too); the colours span the matcher's nearest to it.
    DepthView(const StereoConfig& config, const StereoCalibration& calibration, double far_m);
    // A raw pair (the calibration's size) as a BGR image of `size`: near red, far blue (the turbo colour map,
    // linear in depth), no match black. Empty when the pair is not of the calibration's size.
    cv::Mat render(const cv::Mat& left_bgr, const cv::Mat& right_bgr, cv::Size size) const;
    // The depths the colours span, nearest and farthest, metres.
    double near_m() const { return near_m_; }
    double far_m() const { return far_m_; }

private:
    StereoConfig config_;
    cv::Size image_size_;
    cv::Mat map_[2][2];  // per eye: the rectification maps at full resolution (CV_16SC2 and its table)
    cv::Ptr<cv::StereoMatcher> matcher_;
    int min_disparity_ = 0, num_disparities_ = 16;  // of the half-resolution matcher
    double near_m_ = 0, far_m_ = 0, focal_baseline_ = 0;
};

}  // namespace ranged
