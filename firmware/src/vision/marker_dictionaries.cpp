#include "vision/marker_finder.hpp"

namespace ranged {

const std::vector<MarkerDictionary>& marker_dictionaries() {
    static const std::vector<MarkerDictionary> kAll = {
        {"4x4_50", 4, 50},   {"4x4_100", 4, 100},   {"4x4_250", 4, 250},   {"4x4_1000", 4, 1000},
        {"5x5_50", 5, 50},   {"5x5_100", 5, 100},   {"5x5_250", 5, 250},   {"5x5_1000", 5, 1000},
        {"6x6_50", 6, 50},   {"6x6_100", 6, 100},   {"6x6_250", 6, 250},   {"6x6_1000", 6, 1000},
        {"7x7_50", 7, 50},   {"7x7_100", 7, 100},   {"7x7_250", 7, 250},   {"7x7_1000", 7, 1000},
        {"aruco_original", 5, 1024}, {"apriltag_16h5", 4, 30}, {"apriltag_25h9", 5, 35},
        {"apriltag_36h10", 6, 2320}, {"apriltag_36h11", 6, 587},
    };
    return kAll;
}

const MarkerDictionary* find_marker_dictionary(const std::string& name) {
    for (const auto& d : marker_dictionaries())
        if (name == d.name) return &d;
    return nullptr;
}

}  // namespace ranged
