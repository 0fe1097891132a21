// An image region (a polygon in pixels, as zones and object classes have it) and whether a box is in it.
#pragma once

#include <vector>

#include <opencv2/imgproc.hpp>

#include "config/config.hpp"

namespace ranged {

// A box is in the region when it overlaps it: one of its corners or its centre lies inside the polygon
// (or on its edge). An empty region is the whole image.
inline bool box_in_region(const std::vector<PointPx>& region, const cv::Rect& b) {
    if (region.empty()) return true;
    std::vector<cv::Point2f> poly;
    poly.reserve(region.size());
    for (const auto& p : region) poly.emplace_back(static_cast<float>(p.x), static_cast<float>(p.y));
    const float x0 = static_cast<float>(b.x), y0 = static_cast<float>(b.y);
    const float x1 = static_cast<float>(b.x + b.width), y1 = static_cast<float>(b.y + b.height);
    const cv::Point2f pts[] = {{x0, y0}, {x1, y0}, {x0, y1}, {x1, y1}, {(x0 + x1) / 2, (y0 + y1) / 2}};
    for (const auto& p : pts)
        if (cv::pointPolygonTest(poly, p, false) >= 0) return true;
    return false;
}

// The region's bounding box within the image; the whole image for an empty region.
inline cv::Rect region_box(const std::vector<PointPx>& region, const cv::Rect& image) {
    if (region.empty()) return image;
    std::vector<cv::Point> pts;
    pts.reserve(region.size());
    for (const auto& p : region) pts.emplace_back(static_cast<int>(p.x), static_cast<int>(p.y));
    return cv::boundingRect(pts) & image;
}

}  // namespace ranged
