// Loads the file rangecfg calibrate stereo writes (OpenCV FileStorage: M1 D1 M2 D2 R T R1 R2 P1 P2 Q).
#include "vision/stereo_calibration.hpp"

#include "vision/calibration.hpp"

#include <cmath>

namespace ranged {

bool load_stereo_calibration(const std::string& path, StereoCalibration& c, std::string& error) {
    cv::FileStorage fs;
    if (!open_calibration_file(path, fs, error)) return false;
    if (is_ros_camera_info(fs)) {
        error = path + ": a ROS camera_info file holds one camera; a stereo calibration is one file with M1, D1, M2, D2, R, T, "
                       "R1, R2, P1, P2 and Q (rangecfg calibrate stereo writes it)";
        return false;
    }
    struct Want {
        const char* key;
        cv::Mat* m;
        int rows, cols;  // cols 0: a distortion vector (4, 5, 8, 12 or 14 values)
    };
    const Want wants[] = {{"M1", &c.M1, 3, 3}, {"D1", &c.D1, 1, 0}, {"M2", &c.M2, 3, 3}, {"D2", &c.D2, 1, 0},
                          {"R", &c.R, 3, 3},   {"T", &c.T, 3, 1},   {"R1", &c.R1, 3, 3}, {"R2", &c.R2, 3, 3},
                          {"P1", &c.P1, 3, 4}, {"P2", &c.P2, 3, 4}, {"Q", &c.Q, 4, 4}};
    try {
        for (const auto& w : wants) {
            fs[w.key] >> *w.m;
            if (w.m->empty()) {
                error = path + ": " + w.key + ": missing";
                return false;
            }
            w.m->convertTo(*w.m, CV_64F);
            if (w.cols == 0) {
                *w.m = w.m->reshape(1, 1);
                const int n = w.m->cols;
                if (n != 4 && n != 5 && n != 8 && n != 12 && n != 14) {
                    error = path + ": " + w.key + ": expected 4, 5, 8, 12 or 14 values, found " + std::to_string(n);
                    return false;
                }
            } else if (w.m->rows != w.rows || w.m->cols != w.cols) {
                error = path + ": " + w.key + ": expected a " + std::to_string(w.rows) + "x" + std::to_string(w.cols) +
                        " matrix, found " + std::to_string(w.m->rows) + "x" + std::to_string(w.m->cols);
                return false;
            }
            if (!cv::checkRange(*w.m, true, nullptr, -1e12, 1e12)) {
                error = path + ": " + w.key + ": values must be finite";
                return false;
            }
        }
        int wpx = 0, hpx = 0;
        fs["image_width"] >> wpx;
        fs["image_height"] >> hpx;
        c.image_size = {wpx, hpx};
        if (!fs["rms"].empty()) fs["rms"] >> c.rms_px;
        if (!fs["calibration_time"].empty()) fs["calibration_time"] >> c.calibration_time;
    } catch (const cv::Exception& e) {
        error = path + ": malformed calibration (" + std::string(e.err) + ")";
        return false;
    }
    if (c.image_size.width <= 0 || c.image_size.height <= 0) {
        error = path + ": image_width, image_height: missing or not positive";
        return false;
    }
    if (!(c.focal_px() > 0)) {
        error = path + ": P1: the rectified focal length must be positive";
        return false;
    }
    if (!(std::abs(c.baseline_m()) > 1e-4)) {
        error = path + ": P2: the baseline is zero (the two cameras are at one place)";
        return false;
    }
    c.file = path;
    return true;
}

}  // namespace ranged
