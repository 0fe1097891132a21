// Mono ranging of known-size objects: find them cheaply at low resolution, measure them precisely at full.
#pragma once

#include <array>
#include <deque>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "common/report.hpp"
#include "config/config.hpp"
#include "vision/calibration.hpp"
#include "vision/marker_finder.hpp"

namespace ranged {

struct MonoTimings {
    double detect_ms = 0;   // downscale, colour conversion, threshold, blobs
    double measure_ms = 0;  // full-resolution edges, undistortion, distance
};

// The pixels of an HSV image inside [lo, hi]; a hue range with lo above hi wraps through 0 (red).
void hsv_range_mask(const cv::Mat& hsv, const std::array<int, 3>& lo, const std::array<int, 3>& hi, cv::Mat& out);

class MonoRanger {
public:
    explicit MonoRanger(std::vector<ObjectClass> classes);
    ~MonoRanger();
    MonoRanger(MonoRanger&&) noexcept;

    // Without a calibration the ranger still detects, but reports no distances.
    void set_calibration(std::optional<MonoCalibration> calibration);
    bool calibrated() const { return calibration_.has_value(); }

    // Detects and ranges every configured class in a BGR frame; nearest first.
    std::vector<ObjectReport> process(const cv::Mat& bgr, MonoTimings* timings = nullptr);

    // Lag of the temporal filter in frames (it enters the response time).
    int filter_lag_frames() const;

    // Why the last processed frame was too dark, too bright or too flat for some class to be seen at all
    // (fault class_not_visible), one phrase per such class; empty when every class could be seen.
    const std::string& not_visible() const { return not_visible_; }

    // The class's colour mask of a BGR image (hsv: its HSV, needed for method hsv), with the detection floor of
    // the last processed frame. Used by the stereo ranger.
    void class_mask(const ObjectClass& c, const cv::Mat& bgr, const cv::Mat& hsv, cv::Mat& mask) const;

private:
    struct Track {
        int id;
        size_t class_index;
        std::optional<int> marker_id;
        cv::Point2d centre;
        std::deque<double> history_m;
        int missed = 0;
    };
    struct Candidate {
        size_t class_index;
        cv::Rect bbox;  // full resolution
        std::optional<double> raw_m;
        bool cut_off = false;
        std::optional<double> extent_px, extent_sd_px;
        std::optional<int> marker_id;
    };

    // What the last frame's own light allows, measured once per frame on cheap samples.
    struct Levels {
        double noise_sd = 1;        // grey noise, levels (from adjacent-pixel differences)
        double diff_floor = 30;     // method difference: the least excess of the channel over grey that counts
        double contrast_min = 20;   // the least object-to-background contrast at which an edge is measured
        int grey_span = 255;        // 1st to 99th percentile of grey
        int value_top = 255;        // 99.9th percentile of HSV's V (the brightest channel)
        std::array<int, 3> channel_top{255, 255, 255};  // 99.9th percentile of blue, green, red
        double white_fraction = 0;  // share of pixels with every channel at 250 or more
    };
    void measure_levels(const cv::Mat& bgr, const cv::Mat& small);
    std::string visibility(const ObjectClass& c) const;

    void build_masks(const cv::Mat& small_bgr, const cv::Mat& small_hsv, std::vector<cv::Mat>& masks) const;
    bool shape_fits(const ObjectClass& c, const std::vector<cv::Point>& outline) const;
    std::optional<std::vector<cv::Point>> part_with_shape(const ObjectClass& c, const cv::Mat& patch,
                                                          const cv::Mat& mask) const;
    std::optional<Candidate> measure(size_t class_index, const cv::Mat& bgr, cv::Rect roi) const;
    // How an outline's sides are located to a fraction of a pixel: by the area method from the class's colour and
    // the background's (colour methods), or by the colour gradient's peak (method edges: no colour is known).
    enum class EdgeLocator { Area, Gradient };
    // Measures an object whose outline (in `patch` coordinates; the patch's top left is `patch_tl` in the image)
    // is known: its box, cut_off and, calibrated, its extent along the outline's own axes and its distance.
    // `searched`: the part of the image the outline was looked for in; an outline within `border_px` of its
    // edge may run on beyond it (cut_off).
    std::optional<Candidate> measure_outline(size_t class_index, const cv::Mat& patch, cv::Point patch_tl,
                                             const std::vector<cv::Point>& outline, const cv::Mat& mask,
                                             cv::Rect searched, int border_px, EdgeLocator locator) const;
    // Method edges: the class's objects as closed outlines of strong edges inside its region (edge_outline).
    void find_edges(const cv::Mat& bgr, std::vector<Candidate>& candidates) const;
    std::optional<Candidate> measure_marker(size_t class_index, const MarkerSighting& sighting, const cv::Mat& grey) const;
    void find_markers(const cv::Mat& bgr, std::vector<Candidate>& candidates);
    std::vector<MarkerSighting> search_markers(const MarkerFinder& finder, const std::string& dictionary,
                                               const cv::Mat& grey);
    std::vector<ObjectReport> track(std::vector<Candidate>& candidates);

    std::vector<ObjectClass> classes_;
    std::vector<std::unique_ptr<MarkerFinder>> finders_;  // per class; empty for classes found by colour
    // Per dictionary, the markers of the last frame (where to look again at full resolution), and frames seen.
    std::vector<std::pair<std::string, std::vector<MarkerSighting>>> last_markers_;
    uint64_t marker_frames_ = 0;
    std::optional<MonoCalibration> calibration_;
    std::vector<Track> tracks_;
    int next_id_ = 1;
    int scale_ = 4;
    Levels levels_;
    std::string not_visible_;
};

}  // namespace ranged
