// One captured frame (or stereo pair), stamped where it was captured and where it arrived.
#pragma once

#include <cstdint>

#include <opencv2/core.hpp>

#include "common/clock.hpp"  // monotonic_ns, which stamps arrival_ns

namespace ranged {

struct Frame {
    cv::Mat image;  // BGR, the left image of a pair
    cv::Mat right;  // empty for a single camera
    int64_t index = 0;      // 0-based frame number in its source
    double time_s = 0;      // capture time: the driver timestamp, or index / fps for a file
    int64_t arrival_ns = 0; // CLOCK_MONOTONIC when the frame reached the mailbox (latency starts here)
    uint32_t corrupt_before = 0;  // frames that could not be decoded just before this one
};

}  // namespace ranged
