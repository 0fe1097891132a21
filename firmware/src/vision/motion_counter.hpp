// Moving objects (MOG2 with shadow detection), a tracker with stable ids, and line-crossing counts.
#pragma once

#include <utility>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/video/background_segm.hpp>

#include "common/report.hpp"
#include "config/config.hpp"

namespace ranged {

struct MotionTrack {
    int id;
    cv::Point2d anchor;  // full-resolution pixels
    cv::Rect bbox;
    bool confirmed;
};

class MotionCounter {
public:
    MotionCounter(std::vector<LineConfig> lines, MotionConfig config = {});

    // One frame: updates the background, the tracks and the counts; returns the counts per line.
    std::vector<LineReport> process(const cv::Mat& bgr);
    std::vector<LineReport> counts() const { return counts_; }
    void set_counts(const std::vector<LineReport>& counts);  // restored state, matched by line name
    void reset(int line);                                     // one line's counts, or every line's with -1
    std::vector<MotionTrack> tracks() const;
    // The crossings counted since the last call (their frame is the caller's to set).
    std::vector<CrossingEvent> take_events() { return std::exchange(events_, {}); }

private:
    struct Blob {
        cv::Point2d anchor;
        cv::Rect bbox;
    };
    struct Track {
        int id;
        cv::Point2d anchor, velocity;
        cv::Rect bbox;
        int seen = 1, missed = 0;
        bool confirmed = false;
        std::vector<int> side;                 // per line: -1 or +1 once outside the band, 0 unknown
        std::vector<cv::Point2d> last_outside;  // per line: where it last was outside the band
    };

    std::vector<Blob> find_blobs(const cv::Mat& bgr);
    void observe(Track& t, cv::Point2d p);
    double lines_band_max() const;

    std::vector<LineConfig> lines_;
    MotionConfig config_;
    std::vector<LineReport> counts_;
    std::vector<CrossingEvent> events_;
    cv::Ptr<cv::BackgroundSubtractorMOG2> mog2_;
    std::vector<Track> tracks_;
    int next_id_ = 1;
};

// True when segment p1-p2 intersects segment q1-q2 (the second paper's Ax + By = C test).
bool segments_intersect(cv::Point2d p1, cv::Point2d p2, cv::Point2d q1, cv::Point2d q2);

}  // namespace ranged
