// Loads calibration files written by rangecfg calibrate / rangecfg focal (OpenCV FileStorage YAML).
#include "vision/calibration.hpp"

#include <cmath>
#include <filesystem>

namespace ranged {

namespace {
bool all_finite(const cv::Mat& m) { return cv::checkRange(m, true, nullptr, -1e12, 1e12); }
}  // namespace

bool open_calibration_file(const std::string& path, cv::FileStorage& fs, std::string& error) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) {
        error = path + ": calibration file not found";
        return false;
    }
    try {
        if (!fs.open(path, cv::FileStorage::READ)) {
            error = path + ": not an OpenCV FileStorage file";
            return false;
        }
    } catch (const cv::Exception& e) {
        error = path + ": not a readable calibration file (" + std::string(e.err) + ")";
        return false;
    }
    return true;
}

bool load_mono_calibration(const std::string& path, MonoCalibration& out, std::string& error) {
    cv::FileStorage fs;
    if (!open_calibration_file(path, fs, error)) return false;
    MonoCalibration c;
    c.file = path;
    try {
        fs["camera_matrix"] >> c.camera_matrix;
        fs["distortion_coefficients"] >> c.distortion_coefficients;
        int w = 0, h = 0;
        fs["image_width"] >> w;
        fs["image_height"] >> h;
        c.image_size = {w, h};
        if (!fs["avg_reprojection_error"].empty()) fs["avg_reprojection_error"] >> c.reprojection_error_px;
        if (!fs["calibration_time"].empty()) fs["calibration_time"] >> c.calibration_time;
        int focal_only = 0;
        if (!fs["focal_only"].empty()) fs["focal_only"] >> focal_only;
        c.focal_only = focal_only != 0;
    } catch (const cv::Exception& e) {
        error = path + ": malformed calibration (" + std::string(e.err) + ")";
        return false;
    }
    if (c.camera_matrix.empty()) {
        error = path + ": camera_matrix: missing";
        return false;
    }
    if (c.camera_matrix.rows != 3 || c.camera_matrix.cols != 3) {
        error = path + ": camera_matrix: expected a 3x3 matrix, found " + std::to_string(c.camera_matrix.rows) + "x" +
                std::to_string(c.camera_matrix.cols);
        return false;
    }
    c.camera_matrix.convertTo(c.camera_matrix, CV_64F);
    if (!all_finite(c.camera_matrix) || c.fx() <= 0 || c.fy() <= 0) {
        error = path + ": camera_matrix: fx and fy must be finite and positive";
        return false;
    }
    if (c.distortion_coefficients.empty()) {
        c.distortion_coefficients = cv::Mat::zeros(1, 5, CV_64F);
    } else {
        c.distortion_coefficients = c.distortion_coefficients.reshape(1, 1);
        c.distortion_coefficients.convertTo(c.distortion_coefficients, CV_64F);
        const int n = c.distortion_coefficients.cols;
        if (n != 4 && n != 5 && n != 8 && n != 12 && n != 14) {
            error = path + ": distortion_coefficients: expected 4, 5, 8, 12 or 14 values, found " + std::to_string(n);
            return false;
        }
        if (!all_finite(c.distortion_coefficients)) {
            error = path + ": distortion_coefficients: values must be finite";
            return false;
        }
    }
    if (c.image_size.width <= 0 || c.image_size.height <= 0) {
        error = path + ": image_width, image_height: missing or not positive";
        return false;
    }
    out = c;
    return true;
}

MonoCalibration focal_only_calibration(double focal_px, cv::Size image_size) {
    MonoCalibration c;
    c.camera_matrix = (cv::Mat_<double>(3, 3) << focal_px, 0, (image_size.width - 1) / 2.0, 0, focal_px,
                       (image_size.height - 1) / 2.0, 0, 0, 1);
    c.distortion_coefficients = cv::Mat::zeros(1, 5, CV_64F);
    c.image_size = image_size;
    c.focal_only = true;
    c.file = "(focal_px)";
    return c;
}

}  // namespace ranged
