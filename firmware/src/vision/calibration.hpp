// Mono camera calibration as the daemon uses it: intrinsics, distortion and the image size they hold for.
#pragma once

#include <cstdint>
#include <string>

#include <opencv2/core.hpp>

namespace ranged {

struct MonoCalibration {
    cv::Mat camera_matrix;            // 3x3 CV_64F
    cv::Mat distortion_coefficients;  // 1xN CV_64F (N = 0, 4, 5, 8, 12 or 14)
    cv::Size image_size;
    double reprojection_error_px = 0;
    std::string calibration_time;
    bool focal_only = false;
    std::string file;

    double fx() const { return camera_matrix.at<double>(0, 0); }
    double fy() const { return camera_matrix.at<double>(1, 1); }
};

// Opens a calibration file for reading; false and a message naming the file when it is missing or unreadable.
// OpenCV FileStorage (YAML, XML, JSON) or a ROS camera_info YAML (no "%YAML" line).
constexpr uintmax_t kMaxCalibrationBytes = 1 << 20;
bool open_calibration_file(const std::string& path, cv::FileStorage& fs, std::string& error);

// A ROS camera_info file: one camera's intrinsics as {rows, cols, data}.
bool is_ros_camera_info(const cv::FileStorage& fs);

// Reads and checks a calibration (rangecfg calibrate's, or ROS camera_calibration's camera_info); false and a
// message naming the file and key otherwise.
bool load_mono_calibration(const std::string& path, MonoCalibration& out, std::string& error);

// A focal-length-only calibration: principal point at the image centre, no distortion.
MonoCalibration focal_only_calibration(double focal_px, cv::Size image_size);

}  // namespace ranged
