// Fiducial markers (ArUco and AprilTag dictionaries) found with OpenCV's aruco: the contrib module on bookworm
// (OpenCV 4.6, cv::aruco::detectMarkers), objdetect's cv::aruco::ArucoDetector from OpenCV 4.7 (trixie). One
// interface for both (marker_finder_aruco.cpp); a build whose OpenCV has neither gets marker_finder_none.cpp,
// and the config refuses method = "marker" at start instead of finding nothing.
#pragma once

#include <array>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace ranged {

struct MarkerDictionary {
    const char* name;  // as in the config: "4x4_50", "apriltag_36h11"
    int bits;          // the code's side in cells, without the black border
    int size;          // how many markers (ids 0 to size - 1)
};

// Every dictionary the config accepts (the same list as the schema's marker_dictionary).
const std::vector<MarkerDictionary>& marker_dictionaries();
const MarkerDictionary* find_marker_dictionary(const std::string& name);

// This build finds markers (its OpenCV has aruco).
bool markers_available();

struct MarkerSighting {
    int id = 0;
    // The marker's own top-left, top-right, bottom-right and bottom-left outer corners (OpenCV's order),
    // image pixels, refined to sub-pixel.
    std::array<cv::Point2f, 4> corners;
};

class MarkerFinder {
public:
    // Throws std::runtime_error in a build without markers (the config check refuses the method first).
    explicit MarkerFinder(const MarkerDictionary& dictionary);
    ~MarkerFinder();
    MarkerFinder(const MarkerFinder&) = delete;
    MarkerFinder& operator=(const MarkerFinder&) = delete;

    // Every marker of the dictionary in an 8-bit grey image.
    std::vector<MarkerSighting> find(const cv::Mat& grey) const;
    const MarkerDictionary& dictionary() const { return dictionary_; }

private:
    MarkerDictionary dictionary_;
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

}  // namespace ranged
