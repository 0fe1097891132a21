// Camera health from the image itself: covered (dark), blinded (saturated) or frozen (identical frames).
#pragma once

#include <opencv2/core.hpp>

#include "common/faults.hpp"
#include "config/config.hpp"

namespace ranged {

class ImageHealth {
public:
    explicit ImageHealth(FaultConfig config) : config_(config) {}
    // Checks one frame; returns the image faults it shows (dark, saturated, frozen), with their causes.
    FaultBits check(const cv::Mat& bgr, FaultCauses& causes);

private:
    FaultConfig config_;
    cv::Mat previous_;
    int identical_ = 0;
};

}  // namespace ranged
