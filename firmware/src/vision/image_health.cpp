// Image faults on a 1/8-scale grey thumbnail: cheap enough to run on every frame.
#include "vision/image_health.hpp"

#include <opencv2/imgproc.hpp>

namespace ranged {

FaultBits ImageHealth::check(const cv::Mat& bgr, FaultCauses& causes) {
    cv::Mat small, grey;
    cv::resize(bgr, small, cv::Size(std::max(1, bgr.cols / 8), std::max(1, bgr.rows / 8)), 0, 0, cv::INTER_NEAREST);
    cv::cvtColor(small, grey, cv::COLOR_BGR2GRAY);
    FaultBits f = 0;
    const double mean = cv::mean(grey)[0];
    if (mean < config_.dark_level) {
        f |= fault_bit(Fault::ImageDark);
        set_cause(causes, Fault::ImageDark, "mean grey level " + cv::format("%.1f", mean) + " is below dark_level " +
                                                std::to_string(config_.dark_level) + ": lens covered or scene unlit");
    }
    const double saturated = cv::countNonZero(grey >= 250) / static_cast<double>(grey.total());
    if (saturated > config_.saturated_fraction) {
        f |= fault_bit(Fault::ImageSaturated);
        set_cause(causes, Fault::ImageSaturated,
                  cv::format("%.0f %% of the pixels are saturated, over saturated_fraction %.0f %%: blinded",
                             100 * saturated, 100 * config_.saturated_fraction));
    }
    // A live sensor always has noise: exactly identical frames mean the pipeline upstream is stuck.
    if (!previous_.empty() && previous_.size() == grey.size() && cv::norm(grey, previous_, cv::NORM_L1) == 0) {
        ++identical_;
    } else {
        identical_ = 0;
    }
    previous_ = grey;
    if (identical_ + 1 >= config_.frozen_frames) {
        f |= fault_bit(Fault::ImageFrozen);
        set_cause(causes, Fault::ImageFrozen,
                  std::to_string(identical_ + 1) + " identical frames in a row (frozen_frames " +
                      std::to_string(config_.frozen_frames) + "): the image upstream is stuck");
    }
    return f;
}

}  // namespace ranged
