// Counting by segment intersection between positions of a track: an object that jumps over the line
// between two frames (a quarter of the frame width per frame) is still counted, which a "which side is
// the centre on now" test misses. A band of hysteresis_px around the line absorbs jitter.
#include "vision/motion_counter.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <opencv2/imgproc.hpp>

namespace ranged {

namespace {
double cross(cv::Point2d a, cv::Point2d b) { return a.x * b.y - a.y * b.x; }

// Signed distance of p from the infinite line through a-b, pixels; > 0 on the "in" side.
double signed_distance(const LineConfig& l, cv::Point2d p) {
    const cv::Point2d a(l.from_px.x, l.from_px.y), b(l.to_px.x, l.to_px.y);
    return cross(b - a, p - a) / std::max(1e-9, cv::norm(b - a));
}
}  // namespace

bool segments_intersect(cv::Point2d p1, cv::Point2d p2, cv::Point2d q1, cv::Point2d q2) {
    const double d1 = cross(q2 - q1, p1 - q1), d2 = cross(q2 - q1, p2 - q1);
    const double d3 = cross(p2 - p1, q1 - p1), d4 = cross(p2 - p1, q2 - p1);
    return ((d1 > 0 && d2 < 0) || (d1 < 0 && d2 > 0)) && ((d3 > 0 && d4 < 0) || (d3 < 0 && d4 > 0));
}

MotionCounter::MotionCounter(std::vector<LineConfig> lines, MotionConfig config)
    : lines_(std::move(lines)),
      config_(config),
      mog2_(cv::createBackgroundSubtractorMOG2(config.history, config.var_threshold, config.detect_shadows)) {
    for (const auto& l : lines_) counts_.push_back({l.name, 0, 0});
}

void MotionCounter::set_counts(const std::vector<LineReport>& restored) {
    for (auto& c : counts_)
        for (const auto& r : restored)
            if (r.name == c.name) c.in = r.in, c.out = r.out;
}

void MotionCounter::reset(int line) {
    for (size_t k = 0; k < counts_.size(); ++k)
        if (line < 0 || static_cast<size_t>(line) == k) counts_[k].in = counts_[k].out = 0;
}

std::vector<MotionTrack> MotionCounter::tracks() const {
    std::vector<MotionTrack> out;
    for (const auto& t : tracks_)
        if (t.missed == 0) out.push_back({t.id, t.anchor, t.bbox, t.confirmed});
    return out;
}

std::vector<MotionCounter::Blob> MotionCounter::find_blobs(const cv::Mat& bgr) {
    const double s = config_.scale;
    cv::Mat small, fg;
    if (s < 1.0) cv::resize(bgr, small, cv::Size(), s, s, cv::INTER_AREA);
    else small = bgr;
    mog2_->apply(small, fg, config_.learning_rate);
    // Shadows are 127 in MOG2's mask: keep only the foreground proper (255).
    cv::threshold(fg, fg, 200, 255, cv::THRESH_BINARY);
    static const cv::Mat k3 = cv::getStructuringElement(cv::MORPH_ELLIPSE, {3, 3});
    static const cv::Mat k7 = cv::getStructuringElement(cv::MORPH_ELLIPSE, {7, 7});
    cv::morphologyEx(fg, fg, cv::MORPH_OPEN, k3);
    // A uniform object's foreground is often only its rim: closing joins the fragments into one shape.
    cv::morphologyEx(fg, fg, cv::MORPH_CLOSE, k7);
    std::vector<std::vector<cv::Point>> contours;
    cv::findContours(fg, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
    std::vector<Blob> blobs;
    const double min_area = config_.min_area_px * s * s;
    for (const auto& c : contours) {
        const cv::Moments m = cv::moments(c);
        if (m.m00 < min_area) continue;
        const cv::Rect b = cv::boundingRect(c);
        const cv::Rect full(static_cast<int>(b.x / s), static_cast<int>(b.y / s), static_cast<int>(b.width / s),
                            static_cast<int>(b.height / s));
        // The centroid of the filled outer shape: holes in the mask do not move it.
        cv::Point2d anchor(m.m10 / m.m00 / s, m.m01 / m.m00 / s);
        if (config_.anchor_bottom) anchor = {full.x + full.width / 2.0, static_cast<double>(full.y + full.height)};
        blobs.push_back({anchor, full});
    }
    return blobs;
}

double MotionCounter::lines_band_max() const {
    double band = 0;
    for (const auto& l : lines_) band = std::max(band, l.hysteresis_px);
    return band;
}

void MotionCounter::observe(Track& t, cv::Point2d p) {
    for (size_t k = 0; k < lines_.size(); ++k) {
        const double d = signed_distance(lines_[k], p);
        const double band = lines_[k].hysteresis_px;
        if (std::abs(d) <= band) continue;  // inside the band: no decision
        const int side = d > 0 ? 1 : -1;
        if (t.side[k] != 0 && side != t.side[k] && t.confirmed) {
            // It left the band on the other side; count only when its path crossed the segment itself,
            // not the line's extension beyond an end.
            const cv::Point2d a(lines_[k].from_px.x, lines_[k].from_px.y), b(lines_[k].to_px.x, lines_[k].to_px.y);
            // Lines drawn to the image border should count objects that cross at the border: extend the
            // segment by the band so a path along the very edge still meets it.
            const cv::Point2d dir = (b - a) * (1.0 / std::max(1e-9, cv::norm(b - a)));
            if (segments_intersect(t.last_outside[k], p, a - dir * (band + 1), b + dir * (band + 1))) {
                if (side > 0) ++counts_[k].in;
                else ++counts_[k].out;
                events_.push_back({static_cast<int>(k), side > 0, t.id, 0});
            }
        }
        // An unconfirmed track keeps its first side and where it had it, so that a crossing made while it was
        // being confirmed still counts once it is.
        if (t.confirmed || t.side[k] == 0) {
            t.side[k] = side;
            t.last_outside[k] = p;
        }
    }
}

std::vector<LineReport> MotionCounter::process(const cv::Mat& bgr) {
    const std::vector<Blob> blobs = find_blobs(bgr);
    // Predict every track one frame ahead (constant velocity): fast objects are found where they go.
    std::vector<cv::Point2d> predicted;
    for (const auto& t : tracks_) predicted.push_back(t.anchor + t.velocity);
    // Greedy association by distance to the prediction, nearest pairs first, gated by the blob's size
    // and the track's speed.
    struct Pair {
        double d;
        size_t t, b;
    };
    std::vector<Pair> pairs;
    for (size_t i = 0; i < tracks_.size(); ++i) {
        const double speed = cv::norm(tracks_[i].velocity);
        // A track seen once has no velocity yet: allow a jump of up to a third of the frame width, so an
        // object crossing in a few frames is still followed from its first sighting.
        const double reach = tracks_[i].seen == 1 ? bgr.cols / 3.0 : 0.5 * speed + 20.0;
        for (size_t j = 0; j < blobs.size(); ++j) {
            const double gate = 0.75 * std::max(blobs[j].bbox.width, blobs[j].bbox.height) + reach;
            const double d = cv::norm(predicted[i] - blobs[j].anchor);
            if (d < gate) pairs.push_back({d, i, j});
        }
    }
    std::sort(pairs.begin(), pairs.end(), [](const Pair& a, const Pair& b) { return a.d < b.d; });
    std::vector<bool> t_used(tracks_.size(), false), b_used(blobs.size(), false);
    for (const auto& p : pairs) {
        if (t_used[p.t] || b_used[p.b]) continue;
        t_used[p.t] = b_used[p.b] = true;
        Track& t = tracks_[p.t];
        const cv::Point2d v = blobs[p.b].anchor - t.anchor;
        t.velocity = t.seen == 1 ? v / (1.0 + t.missed) : 0.5 * t.velocity + 0.5 * v / (1.0 + t.missed);
        t.anchor = blobs[p.b].anchor;
        t.bbox = blobs[p.b].bbox;
        t.missed = 0;
        ++t.seen;
        if (!t.confirmed && t.seen >= config_.confirm_frames) t.confirmed = true;
        observe(t, t.anchor);
    }
    const cv::Rect frame_rect(0, 0, bgr.cols, bgr.rows);
    auto touches_border = [&](const cv::Rect& b) {
        return b.x <= 1 || b.y <= 1 || b.x + b.width >= bgr.cols - 1 || b.y + b.height >= bgr.rows - 1;
    };
    for (size_t i = 0; i < tracks_.size(); ++i) {
        if (t_used[i]) continue;
        Track& t = tracks_[i];
        ++t.missed;
        t.anchor += t.velocity;  // bridge an occlusion on its velocity; counts only on seen positions...
        // ...except when it has just left the view: its blob was clipped by the border, so its centre never
        // reached a line along that border. Its position two frames on (outside) decides such a line.
        if (t.missed == 1 && t.confirmed && touches_border(t.bbox)) {
            const cv::Point2d beyond = t.anchor + t.velocity;
            if (!frame_rect.contains(cv::Point(static_cast<int>(beyond.x), static_cast<int>(beyond.y))))
                observe(t, beyond);
        }
    }
    tracks_.erase(std::remove_if(tracks_.begin(), tracks_.end(),
                                 [&](const Track& t) {
                                     return t.missed > config_.max_missed_frames || (!t.confirmed && t.missed > 0);
                                 }),
                  tracks_.end());
    for (size_t j = 0; j < blobs.size(); ++j) {
        if (b_used[j]) continue;
        Track t{next_id_++, blobs[j].anchor, {0, 0}, blobs[j].bbox, 1, 0, config_.confirm_frames <= 1,
                std::vector<int>(lines_.size(), 0), std::vector<cv::Point2d>(lines_.size(), blobs[j].anchor)};
        const cv::Rect& b = blobs[j].bbox;
        if (touches_border(b)) {
            // Born at the border: it came from outside. Its first side, for each line, is that of a point just
            // beyond the border it touches, so a line along that border sees it cross on the way in.
            cv::Point2d outside = t.anchor;
            if (b.x <= 1) outside.x = -lines_band_max() - 2;
            else if (b.x + b.width >= bgr.cols - 1) outside.x = bgr.cols + lines_band_max() + 2;
            else if (b.y <= 1) outside.y = -lines_band_max() - 2;
            else outside.y = bgr.rows + lines_band_max() + 2;
            observe(t, outside);
        }
        observe(t, t.anchor);
        tracks_.push_back(t);
    }
    return counts_;
}

}  // namespace ranged
