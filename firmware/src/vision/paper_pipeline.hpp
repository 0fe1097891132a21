// The first paper's mono pipeline written straight with OpenCV: the baseline the benchmark compares against.
#pragma once

#include <optional>

#include <opencv2/core.hpp>

namespace ranged {

struct PaperResult {
    cv::Rect bbox;
    std::optional<double> distance_m;
};

// Median filter, red minus grey, Otsu, morphology, edges, largest contour's box, D = L * F / W.
PaperResult paper_mono_pipeline(const cv::Mat& bgr, double focal_px, double size_m);

}  // namespace ranged
