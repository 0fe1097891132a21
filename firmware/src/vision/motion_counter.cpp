// Counting by segment intersection between consecutive frames: a fast object that jumps over the line
// between two frames is still counted, which a "which side is the centre on" test misses.
#include "vision/motion_counter.hpp"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

namespace ranged {

namespace {
double cross(cv::Point2d a, cv::Point2d b) { return a.x * b.y - a.y * b.x; }
int sign_of(double v) { return (v > 0) - (v < 0); }
}  // namespace

bool segments_intersect(cv::Point2d p1, cv::Point2d p2, cv::Point2d q1, cv::Point2d q2) {
    const double d1 = cross(q2 - q1, p1 - q1), d2 = cross(q2 - q1, p2 - q1);
    const double d3 = cross(p2 - p1, q1 - p1), d4 = cross(p2 - p1, q2 - p1);
    return ((d1 > 0 && d2 < 0) || (d1 < 0 && d2 > 0)) && ((d3 > 0 && d4 < 0) || (d3 < 0 && d4 > 0));
}

MotionCounter::MotionCounter(std::vector<LineConfig> lines)
    : lines_(std::move(lines)), mog2_(cv::createBackgroundSubtractorMOG2(500, 16.0, true)) {
    for (const auto& l : lines_) counts_.push_back({l.name, 0, 0});
}

std::vector<LineReport> MotionCounter::counts() const { return counts_; }

void MotionCounter::set_counts(const std::vector<LineReport>& restored) {
    for (auto& c : counts_)
        for (const auto& r : restored)
            if (r.name == c.name) c.in = r.in, c.out = r.out;
}

void MotionCounter::reset(int line) {
    for (size_t k = 0; k < counts_.size(); ++k)
        if (line < 0 || static_cast<size_t>(line) == k) counts_[k].in = counts_[k].out = 0;
}

void MotionCounter::count_crossing(Track& t, cv::Point2d from, cv::Point2d to) {
    for (size_t k = 0; k < lines_.size(); ++k) {
        const cv::Point2d a(lines_[k].from_px.x, lines_[k].from_px.y), b(lines_[k].to_px.x, lines_[k].to_px.y);
        if (!segments_intersect(from, to, a, b)) continue;
        // "in": (to - from) x (p - from) goes from < 0 to > 0.
        const int after = sign_of(cross(b - a, to - a));
        if (after == 0 || t.side[k] == after) continue;  // at most one count per direction until it crosses back
        t.side[k] = after;
        if (after > 0) ++counts_[k].in;
        else ++counts_[k].out;
    }
}

std::vector<LineReport> MotionCounter::process(const cv::Mat& bgr) {
    cv::Mat small, fg;
    cv::resize(bgr, small, cv::Size(), scale_, scale_, cv::INTER_AREA);
    mog2_->apply(small, fg);
    // Shadows are marked 127 by MOG2: keep only the foreground proper (255).
    cv::threshold(fg, fg, 200, 255, cv::THRESH_BINARY);
    static const cv::Mat k3 = cv::getStructuringElement(cv::MORPH_ELLIPSE, {3, 3});
    cv::morphologyEx(fg, fg, cv::MORPH_OPEN, k3);
    cv::morphologyEx(fg, fg, cv::MORPH_CLOSE, k3, {-1, -1}, 2);
    cv::Mat labels, stats, centroids;
    const int n = cv::connectedComponentsWithStats(fg, labels, stats, centroids, 8, CV_32S);
    const double min_area = 150 * scale_ * scale_;
    std::vector<cv::Point2d> blobs;
    std::vector<double> sizes;
    for (int l = 1; l < n; ++l) {
        if (stats.at<int>(l, cv::CC_STAT_AREA) < min_area) continue;
        blobs.emplace_back(centroids.at<double>(l, 0) / scale_, centroids.at<double>(l, 1) / scale_);
        sizes.push_back(std::max(stats.at<int>(l, cv::CC_STAT_WIDTH), stats.at<int>(l, cv::CC_STAT_HEIGHT)) / scale_);
    }
    for (auto& t : tracks_) ++t.missed;
    std::vector<bool> taken(tracks_.size(), false);
    for (size_t i = 0; i < blobs.size(); ++i) {
        int best = -1;
        double best_d = std::max(60.0, 2.0 * sizes[i]);
        for (size_t j = 0; j < tracks_.size(); ++j) {
            if (taken[j]) continue;
            const double d = cv::norm(tracks_[j].anchor - blobs[i]);
            if (d < best_d) best_d = d, best = static_cast<int>(j);
        }
        if (best < 0) {
            Track t{next_id_++, blobs[i], 0, std::vector<int>(lines_.size(), 0)};
            for (size_t k = 0; k < lines_.size(); ++k) {
                const cv::Point2d a(lines_[k].from_px.x, lines_[k].from_px.y), b(lines_[k].to_px.x, lines_[k].to_px.y);
                t.side[k] = sign_of(cross(b - a, blobs[i] - a));
            }
            tracks_.push_back(t);
            taken.push_back(true);
            continue;
        }
        Track& t = tracks_[static_cast<size_t>(best)];
        taken[static_cast<size_t>(best)] = true;
        count_crossing(t, t.anchor, blobs[i]);
        t.anchor = blobs[i];
        t.missed = 0;
    }
    tracks_.erase(std::remove_if(tracks_.begin(), tracks_.end(), [](const Track& t) { return t.missed > 5; }),
                  tracks_.end());
    return counts_;
}

}  // namespace ranged
