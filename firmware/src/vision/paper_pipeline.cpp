// Baseline only (bench and accuracy comparison); the daemon uses MonoRanger.
#include "vision/paper_pipeline.hpp"

#include <vector>

#include <opencv2/imgproc.hpp>

namespace ranged {

PaperResult paper_mono_pipeline(const cv::Mat& bgr, double focal_px, double size_m) {
    cv::Mat filtered, grey, red, diff, binary, edges;
    cv::medianBlur(bgr, filtered, 3);
    cv::cvtColor(filtered, grey, cv::COLOR_BGR2GRAY);
    cv::extractChannel(filtered, red, 2);
    cv::subtract(red, grey, diff);
    cv::threshold(diff, binary, 0, 255, cv::THRESH_BINARY | cv::THRESH_OTSU);
    const cv::Mat kernel = cv::getStructuringElement(cv::MORPH_ELLIPSE, {5, 5});
    cv::morphologyEx(binary, binary, cv::MORPH_OPEN, kernel);
    cv::morphologyEx(binary, binary, cv::MORPH_CLOSE, kernel);
    cv::Canny(binary, edges, 50, 150);
    std::vector<std::vector<cv::Point>> contours;
    cv::findContours(edges, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
    PaperResult r;
    double best = 0;
    for (const auto& c : contours) {
        const cv::Rect b = cv::boundingRect(c);
        if (b.area() > best) best = b.area(), r.bbox = b;
    }
    if (best > 0 && r.bbox.width > 0) r.distance_m = size_m * focal_px / r.bbox.width;
    return r;
}

}  // namespace ranged
