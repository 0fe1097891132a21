// Moving objects (MOG2 with shadow detection), a tracker with stable ids, and line-crossing counts.
#pragma once

#include <cstdint>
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

// What the counter has learnt of one person's size in this scene: the width and height of blobs that were one
// object (tracked alone and steady), as a function of the image row, for perspective.
class SceneScale {
public:
    explicit SceneScale(int image_rows = 0);
    void learn(const cv::Rect& bbox);
    // The expected single-object size at a row (centre of the box), or 0 x 0 while too little is known.
    cv::Size2d expected(double row) const;
    size_t samples() const { return samples_; }

private:
    struct Band {
        std::vector<double> width, height;  // the newest samples, a ring
        size_t next = 0;
    };
    struct Known {
        double row;
        cv::Size2d size;
    };
    const std::vector<Known>& known() const;
    int rows_ = 0;
    std::vector<Band> bands_;
    size_t samples_ = 0;
    mutable std::vector<Known> known_;  // the bands' medians, made again after a learn()
    mutable bool dirty_ = true;
};

class MotionCounter {
public:
    MotionCounter(std::vector<LineConfig> lines, MotionConfig config = {});

    // One frame: updates the background, the tracks and the counts; returns the counts per line. frame_index is
    // the frame's number for the events (the capture's, which skips dropped frames); -1 counts the calls.
    std::vector<LineReport> process(const cv::Mat& bgr, int64_t frame_index = -1);
    std::vector<LineReport> counts() const { return counts_; }
    void set_counts(const std::vector<LineReport>& counts);  // restored state, matched by line name
    void reset(int line);                                     // one line's counts, or every line's with -1
    // New end points for line k (drawn on the web page); its counts carry over.
    void set_line(size_t k, PointPx from_px, PointPx to_px);
    std::vector<MotionTrack> tracks() const;
    // The crossings counted since the last call, each with the frame on which the object crossed: a crossing is
    // counted once the object has settled on the new side, so that frame is a little earlier than the count's.
    std::vector<CrossingEvent> take_events() { return std::exchange(events_, {}); }
    const SceneScale& scene_scale() const { return scale_model_; }

private:
    struct Blob {
        cv::Point2d anchor;
        cv::Rect bbox;                  // full resolution
        std::vector<cv::Point> pixels;  // the filled shape, at the processing scale
    };
    struct LineState {
        int side = 0;              // -1 or +1: the settled side, 0 unknown
        cv::Point2d last_outside;  // where it last was outside the band on the settled side
        int pending = 0;           // observations beyond the band on the other side, not yet a count
        int64_t crossed_frame = -1;  // the first frame it was seen across the line from its settled side
    };
    struct Track {
        int id;
        cv::Point2d anchor, velocity;
        cv::Rect bbox;
        int seen = 1, missed = 0;
        cv::Rect body;               // the whole object, where a part of it was not seen
        std::vector<int> heights;    // recent whole, unclipped box heights
        int partial_run = 0;         // consecutive frames seen shorter than the body
        bool confirmed = false;
        bool absorbed = false;  // merged into another track (pieces of one object): ends without a count
        bool own_blob = false;  // matched last to a blob of its own (not shared, not missed)
        int alone = 0;  // consecutive frames matched to a blob of its own, away from the border
        std::vector<LineState> lines;
    };

    std::vector<Blob> find_blobs(const cv::Mat& bgr);
    std::vector<Blob> split(const Blob& blob, const std::vector<cv::Point2d>& seeds_px) const;
    std::vector<Blob> split_oversized(std::vector<Blob> blobs) const;
    std::vector<Blob> merge_fragments(std::vector<Blob> blobs) const;
    Blob blob_from_points(const std::vector<cv::Point>& points) const;
    void observe(Track& t, cv::Point2d p, bool left_view = false);
    void commit(Track& t, size_t k, int side, cv::Point2d p);
    void update(Track& t, const Blob& b);
    static double body_height(const Track& t);
    static bool moving_together(const Track& a, const Track& b);
    double band(size_t k, const Track& t) const;
    double lines_band_max() const;

    std::vector<LineConfig> lines_;
    MotionConfig config_;
    std::vector<LineReport> counts_;
    std::vector<CrossingEvent> events_;
    cv::Ptr<cv::BackgroundSubtractorMOG2> mog2_;
    std::vector<Track> tracks_;
    SceneScale scale_model_;
    cv::Size frame_size_;
    int64_t frame_ = -1;  // calls to process
    int64_t index_ = -1;  // this frame's number for events
    int next_id_ = 1;
};

// True when segment p1-p2 intersects segment q1-q2 (the second paper's Ax + By = C test).
bool segments_intersect(cv::Point2d p1, cv::Point2d p2, cv::Point2d q1, cv::Point2d q2);

}  // namespace ranged
