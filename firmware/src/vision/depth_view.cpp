#include "vision/depth_view.hpp"

#include <algorithm>

#include <opencv2/imgproc.hpp>

#include "vision/stereo_ranger.hpp"

namespace ranged {

DepthView::DepthView(const StereoConfig& config, const StereoCalibration& cal, double far_m)
    : config_(config), image_size_(cal.image_size) {
    cv::initUndistortRectifyMap(cal.M1, cal.D1, cal.R1, cal.P1, cal.image_size, CV_16SC2, map_[0][0], map_[0][1]);
    cv::initUndistortRectifyMap(cal.M2, cal.D2, cal.R2, cal.P2, cal.image_size, CV_16SC2, map_[1][0], map_[1][1]);
    // Half resolution: a quarter of the work, and a view of 640 px or less shows no more.
    StereoConfig half = config;
    half.num_disparities = std::max(16, (config.num_disparities / 2 + 15) / 16 * 16);
    half.min_disparity = config.min_disparity / 2;
    half.block_size = std::max(5, (config.block_size / 2) | 1);
    half.speckle_window_px = config.speckle_window_px / 4;
    matcher_ = StereoRanger::make_matcher(half);
    min_disparity_ = half.min_disparity;
    num_disparities_ = half.num_disparities;
    // Depth from full-resolution disparity: twice the half-resolution one.
    focal_baseline_ = cal.focal_px() * cal.baseline_m();
    near_m_ = focal_baseline_ / (2.0 * (min_disparity_ + num_disparities_));
    far_m_ = std::max(far_m, 2 * near_m_);
}

cv::Mat DepthView::render(const cv::Mat& left_bgr, const cv::Mat& right_bgr, cv::Size size) const {
    if (left_bgr.size() != image_size_ || right_bgr.size() != image_size_) return {};
    cv::Mat grey[2];
    const cv::Mat* raw[2] = {&left_bgr, &right_bgr};
    for (int eye = 0; eye < 2; ++eye) {
        cv::Mat g, rect;
        cv::cvtColor(*raw[eye], g, cv::COLOR_BGR2GRAY);
        cv::remap(g, rect, map_[eye][0], map_[eye][1], cv::INTER_LINEAR);
        cv::pyrDown(rect, grey[eye]);
    }
    cv::Mat disp16;
    matcher_->compute(grey[0], grey[1], disp16);
    // Fixed point (4 fraction bits); a pixel with no match has min_disparity - 1.
    cv::Mat disp;
    disp16.convertTo(disp, CV_32F, 1.0 / 16);
    cv::Mat valid = disp >= std::max(min_disparity_, 0) + 0.5;  // a disparity under half a pixel is no depth
    // Depth (full-resolution disparity is twice this one's), linear from near (turbo's red, 250) to far (its
    // blue, 40; its darkest purple below that would read as no match): a person reads metres off the view.
    cv::Mat depth_m = focal_baseline_ / (2.0 * cv::max(disp, 0.5));
    constexpr double kNear = 250, kFar = 40;
    const double scale = (kFar - kNear) / (far_m_ - near_m_);
    cv::Mat level;
    depth_m.convertTo(level, CV_32F, scale, kNear - scale * near_m_);
    level = cv::max(level, kFar);
    level.convertTo(level, CV_8U);
    cv::Mat colour;
    cv::applyColorMap(level, colour, cv::COLORMAP_TURBO);
    colour.setTo(cv::Scalar::all(0), ~valid);
    // The matcher's left margin (no disparity can be found there) is black too, as it is.
    cv::Mat out;
    cv::resize(colour, out, size, 0, 0, cv::INTER_NEAREST);
    return out;
}

}  // namespace ranged
