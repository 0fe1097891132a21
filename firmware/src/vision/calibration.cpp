// Loads calibration files written by rangecfg calibrate / rangecfg focal (OpenCV FileStorage YAML).
#include "vision/calibration.hpp"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <vector>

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
    // Read whole and parsed from memory: OpenCV refuses a YAML file without its "%YAML" line, which a ROS
    // camera_info file (camera_calibration's output) does not have.
    const auto size = std::filesystem::file_size(path, ec);
    if (ec || size > kMaxCalibrationBytes) {
        error = path + ": " + (ec ? "cannot be read (" + ec.message() + ")" : std::to_string(size) + " bytes; a calibration file is at most " +
                                                                     std::to_string(kMaxCalibrationBytes) + " bytes");
        return false;
    }
    std::ifstream in(path, std::ios::binary);
    std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (!in.good() && !in.eof()) {
        error = path + ": cannot be read";
        return false;
    }
    // A ROS camera_info file is YAML with camera_matrix as a top-level key; anything else is parsed as it is.
    const bool ros = text.compare(0, 5, "%YAML") != 0 &&
                     (text.rfind("camera_matrix:", 0) == 0 || text.find("\ncamera_matrix:") != std::string::npos);
    if (ros) text = "%YAML:1.0\n---\n" + text;
    try {
        if (!fs.open(text, cv::FileStorage::READ | cv::FileStorage::MEMORY)) {
            error = path + ": not an OpenCV FileStorage file";
            return false;
        }
    } catch (const cv::Exception& e) {
        error = path + ": not a readable calibration file (" + std::string(e.err) + ")";
        return false;
    }
    return true;
}

bool is_ros_camera_info(const cv::FileStorage& fs) {
    const cv::FileNode k = fs["camera_matrix"];
    return k.isMap() && !k["data"].empty() && k["dt"].empty();
}

namespace {

// A matrix as OpenCV writes it (!!opencv-matrix) or as ROS does ({rows, cols, data: [...]}).
void read_matrix(const cv::FileNode& node, cv::Mat& out) {
    if (!node.isMap() || node["data"].empty() || !node["dt"].empty()) {
        node >> out;
        return;
    }
    int rows = 0, cols = 0;
    node["rows"] >> rows;
    node["cols"] >> cols;
    const cv::FileNode data = node["data"];
    std::vector<double> values;
    for (const auto& v : data) {
        if (!v.isReal() && !v.isInt()) throw cv::Exception(cv::Error::StsParseError, "data: a value is not a number", "", "", 0);
        values.push_back(static_cast<double>(v));
    }
    if (rows <= 0 || cols <= 0 || static_cast<size_t>(rows) * static_cast<size_t>(cols) != values.size())
        throw cv::Exception(cv::Error::StsParseError,
                            "rows x cols (" + std::to_string(rows) + "x" + std::to_string(cols) + ") does not match the " +
                                std::to_string(values.size()) + " data values",
                            "", "", 0);
    out = cv::Mat(values, true).reshape(1, rows);
}

}  // namespace

bool load_mono_calibration(const std::string& path, MonoCalibration& out, std::string& error) {
    cv::FileStorage fs;
    if (!open_calibration_file(path, fs, error)) return false;
    MonoCalibration c;
    c.file = path;
    try {
        read_matrix(fs["camera_matrix"], c.camera_matrix);
        read_matrix(fs["distortion_coefficients"], c.distortion_coefficients);
        // ROS's fisheye model is not the pinhole-plus-polynomial model the daemon undistorts with.
        std::string model;
        if (!fs["distortion_model"].empty()) fs["distortion_model"] >> model;
        if (!model.empty() && model != "plumb_bob" && model != "rational_polynomial") {
            error = path + ": distortion_model: \"" + model + "\" is not supported; expected plumb_bob or rational_polynomial";
            return false;
        }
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
