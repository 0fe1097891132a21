// Closed outlines of strong edges: how method "edges" finds an object that colour cannot separate from its
// surroundings (the first paper's edges and bounding box, with a shape check in place of the box).
#pragma once

#include <functional>
#include <vector>

#include <opencv2/core.hpp>

namespace ranged {

struct EdgeOutlineParams {
    // The least Canny high threshold (Sobel L1 magnitude, about 4 x the step in grey levels over one pixel): a
    // floor from the frame's noise, so a flat scene's noise is never an outline.
    double min_high = 40;
    // Outlines smaller or larger than these (filled area, pixels) are not objects of the class.
    double min_area_px = 40;
    double max_area_px = 1e12;
    // The most edge components looked at, largest first: bounds the time on a cluttered scene.
    size_t max_components = 16;
    // Enough outlines: the search stops when it has this many.
    size_t max_outlines = 4;
};

// The outlines in `image` (grey or BGR: a colour edge counts in its strongest channel) whose filled shape `fits`,
// none inside one found before, those of the strongest edges first. Edges are Canny's, with the high threshold at
// 0.5, then 0.3, then 0.18 of the 99.9th percentile of the image's gradient magnitude (the strongest edges of this
// scene, whatever its light), never under `min_high` nor three times the magnitude's median (the noise's: most of
// a scene is flat), and the low threshold at half the high one, never under twice that median. Each connected set
// of edges is one candidate, its outer outline filled (edges inside the object, print or a pattern, are inside its
// outline; an object inside a larger closed outline is therefore not found apart from it). A candidate that does
// not fit is opened by a disc of 5, 10 and 20 % of its smaller side: thin things that touch the object (a stripe,
// a cable, texture) come off, and the largest part that fits is the object. The image's outermost 3 pixels carry
// no edges (a sensor's border rows), so an object cut off by the image's edge still closes there.
std::vector<std::vector<cv::Point>> edge_outlines(const cv::Mat& image, const EdgeOutlineParams& params,
                                                  const std::function<bool(const std::vector<cv::Point>&)>& fits);

}  // namespace ranged
