// Markers with OpenCV's aruco. OpenCV 4.6 (bookworm) has it in the contrib module (free functions taking
// Ptr<Dictionary> and Ptr<DetectorParameters>); OpenCV 4.7 moved it into objdetect as cv::aruco::ArucoDetector
// with value types. The dictionaries' enum is the same in both.
#include <stdexcept>

#include <opencv2/core/version.hpp>
#if CV_VERSION_MAJOR > 4 || (CV_VERSION_MAJOR == 4 && CV_VERSION_MINOR >= 7)
#define RANGED_ARUCO_DETECTOR 1
#include <opencv2/objdetect/aruco_detector.hpp>
#else
#include <opencv2/aruco.hpp>
#endif

#include "vision/marker_finder.hpp"

namespace ranged {

// marker_dictionaries() lists the dictionaries in OpenCV's enum order: the index is the enum value.
static_assert(cv::aruco::DICT_4X4_50 == 0 && cv::aruco::DICT_7X7_1000 == 15 && cv::aruco::DICT_ARUCO_ORIGINAL == 16 &&
                  cv::aruco::DICT_APRILTAG_36h11 == 20,
              "OpenCV's dictionary enum changed order");

bool markers_available() { return true; }

namespace {
// The detector thresholds the image once per window size (3 to 23 px, step 10, by default). Two windows, 7 and
// 17, find the same markers from 18 px to 200 px across in the recordings here at two thirds of the cost; the
// 3 px window mostly thresholds noise. Corners are not refined by the detector: cornerSubPix pulls an L-shaped
// corner inward (0.1 to 0.4 px, 2 % of distance at 3 m); the ranger fits the sides instead.
constexpr int kThresholdWindowMinPx = 7, kThresholdWindowMaxPx = 17;
}  // namespace

struct MarkerFinder::Impl {
#ifdef RANGED_ARUCO_DETECTOR
    cv::aruco::ArucoDetector detector;
    explicit Impl(int dict) : detector(cv::aruco::getPredefinedDictionary(dict), parameters()) {}
    static cv::aruco::DetectorParameters parameters() {
        cv::aruco::DetectorParameters p;
        p.cornerRefinementMethod = cv::aruco::CORNER_REFINE_NONE;
        p.adaptiveThreshWinSizeMin = kThresholdWindowMinPx;
        p.adaptiveThreshWinSizeMax = kThresholdWindowMaxPx;
        return p;
    }
    void detect(const cv::Mat& grey, std::vector<std::vector<cv::Point2f>>& corners, std::vector<int>& ids) const {
        detector.detectMarkers(grey, corners, ids);
    }
#else
    cv::Ptr<cv::aruco::Dictionary> dictionary;
    cv::Ptr<cv::aruco::DetectorParameters> params;
    explicit Impl(int dict)
        : dictionary(cv::aruco::getPredefinedDictionary(dict)), params(cv::aruco::DetectorParameters::create()) {
        params->cornerRefinementMethod = cv::aruco::CORNER_REFINE_NONE;
        params->adaptiveThreshWinSizeMin = kThresholdWindowMinPx;
        params->adaptiveThreshWinSizeMax = kThresholdWindowMaxPx;
    }
    void detect(const cv::Mat& grey, std::vector<std::vector<cv::Point2f>>& corners, std::vector<int>& ids) const {
        cv::aruco::detectMarkers(grey, dictionary, corners, ids, params);
    }
#endif
};

MarkerFinder::MarkerFinder(const MarkerDictionary& dictionary) : dictionary_(dictionary) {
    const auto& all = marker_dictionaries();
    for (size_t i = 0; i < all.size(); ++i)
        if (&all[i] == &dictionary || std::string(all[i].name) == dictionary.name)
            impl_ = std::make_unique<Impl>(static_cast<int>(i));
    if (!impl_) throw std::runtime_error(std::string("unknown marker dictionary ") + dictionary.name);
}

MarkerFinder::~MarkerFinder() = default;

std::vector<MarkerSighting> MarkerFinder::find(const cv::Mat& grey) const {
    std::vector<std::vector<cv::Point2f>> corners;
    std::vector<int> ids;
    impl_->detect(grey, corners, ids);
    std::vector<MarkerSighting> out;
    for (size_t i = 0; i < ids.size() && i < corners.size(); ++i) {
        if (corners[i].size() != 4) continue;
        MarkerSighting s;
        s.id = ids[i];
        for (size_t k = 0; k < 4; ++k) s.corners[k] = corners[i][k];
        out.push_back(s);
    }
    return out;
}

}  // namespace ranged
