// Stereo calibration as the daemon uses it: both cameras, their relation, and the rectification.
#pragma once

#include <string>

#include <opencv2/core.hpp>

namespace ranged {

struct StereoCalibration {
    cv::Mat M1, D1, M2, D2, R, T, R1, R2, P1, P2, Q;
    cv::Size image_size;
    double rms_px = 0;
    std::string calibration_time, file;

    double focal_px() const { return P1.at<double>(0, 0); }
    // The rectified baseline: P2's Tx is -f * B.
    double baseline_m() const { return -P2.at<double>(0, 3) / P2.at<double>(0, 0); }
};

// Reads and checks the file (keys, matrix sizes, finite values, a non-zero baseline); false and a message
// naming the file and key otherwise.
bool load_stereo_calibration(const std::string& path, StereoCalibration& out, std::string& error);

}  // namespace ranged
