// Splits a side-by-side frame; both halves share one timestamp, so they are a perfect pair.
#include "capture/sbs_source.hpp"

namespace ranged {

ReadStatus SideBySideSource::read(Frame& frame) {
    Frame whole;
    const ReadStatus st = inner_->read(whole);
    frame.index = whole.index;
    frame.time_s = whole.time_s;
    if (st != ReadStatus::Ok) return st;
    if (whole.image.cols < 2 || whole.image.cols % 2 != 0) return ReadStatus::Corrupt;
    const int half = whole.image.cols / 2;
    // Clone so each half is continuous in memory (the matchers and remap are faster on it).
    frame.image = whole.image(cv::Rect(0, 0, half, whole.image.rows)).clone();
    frame.right = whole.image(cv::Rect(half, 0, half, whole.image.rows)).clone();
    return ReadStatus::Ok;
}

}  // namespace ranged
