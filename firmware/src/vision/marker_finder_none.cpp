// A build whose OpenCV has no aruco (neither the contrib module nor OpenCV 4.7's objdetect): no markers. The
// config check refuses method = "marker" with this reason, so nothing reaches the constructor.
#include <stdexcept>

#include "vision/marker_finder.hpp"

namespace ranged {

struct MarkerFinder::Impl {};

bool markers_available() { return false; }

MarkerFinder::MarkerFinder(const MarkerDictionary& dictionary) : dictionary_(dictionary) {
    throw std::runtime_error("this build of ranged has no marker support (its OpenCV has no aruco module)");
}

MarkerFinder::~MarkerFinder() = default;

std::vector<MarkerSighting> MarkerFinder::find(const cv::Mat&) const { return {}; }

}  // namespace ranged
