// Moving objects (MOG2 with shadow detection), a tracker with stable ids, and line-crossing counts.
#pragma once

#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/video/background_segm.hpp>

#include "common/report.hpp"
#include "config/config.hpp"

namespace ranged {

class MotionCounter {
public:
    explicit MotionCounter(std::vector<LineConfig> lines);

    // One frame: updates the background, the tracks and the counts; returns the counts per line.
    std::vector<LineReport> process(const cv::Mat& bgr);
    std::vector<LineReport> counts() const;
    void set_counts(const std::vector<LineReport>& counts);  // restored state, matched by line name
    void reset(int line);  // one line's counts, or every line's with -1

private:
    struct Track {
        int id;
        cv::Point2d anchor;  // full-resolution pixels
        int missed = 0;
        std::vector<int> side;  // per line: -1, 0, +1 of the last counted side
    };

    void count_crossing(Track& t, cv::Point2d from, cv::Point2d to);

    std::vector<LineConfig> lines_;
    std::vector<LineReport> counts_;
    cv::Ptr<cv::BackgroundSubtractorMOG2> mog2_;
    std::vector<Track> tracks_;
    int next_id_ = 1;
    double scale_ = 0.5;
};

// True when segment p1-p2 intersects segment q1-q2 (the second paper's Ax + By = C test).
bool segments_intersect(cv::Point2d p1, cv::Point2d p2, cv::Point2d q1, cv::Point2d q2);

}  // namespace ranged
