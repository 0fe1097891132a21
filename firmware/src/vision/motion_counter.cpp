// Counting by segment intersection between positions of a track: an object that jumps over the line
// between two frames (a quarter of the frame width per frame) is still counted, which a "which side is
// the centre on now" test misses. A band of hysteresis_px around the line absorbs jitter, and a crossing
// counts only once the object has been seen settled on the new side (a centroid that wobbles across the band
// as legs swing is not a passage); the event keeps the frame on which it crossed.
//
// Real footage breaks a person up and joins people together; each step below answers one thing seen on the
// hand-annotated recordings (tests/data/crossings):
// - dark or light clothes pass MOG2's shadow test in a grey scene: shadow regions that foreground encloses are
//   kept as the object's;
// - a shirt and trousers are two blobs: pieces one above the other that together are one person's size are one
//   blob, and tracks that followed the pieces apart become one when they meet, if they move together;
// - legs the colour of the floor come and go: each track keeps its body's height, and a box that is suddenly
//   shorter is completed from the end that is where the track's motion puts it; the anchor (centre or bottom)
//   is that body's;
// - people who walk into each other are one blob: the tracks share it, its pixels going to the nearest of their
//   predicted positions, so each keeps its identity and is measured, not guessed, until they separate;
// - a group that arrives together is one blob from the start: a blob much wider than one person at its row (the
//   scene's single-person size, learnt online from tracks that were alone and steady) is split into as many
//   parts (k-means on its pixels), unless it is an object followed alone at that width (a box coming nearer).
#include "vision/motion_counter.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <tuple>

#include <opencv2/imgproc.hpp>

namespace ranged {

namespace {
// Observations on the new side, beyond the band, before a crossing counts.
constexpr int kSettleObservations = 2;
// Scene scale: row bands, the samples a band keeps and needs before it is used.
constexpr int kScaleBands = 8;
constexpr size_t kScaleRing = 64, kScaleMinSamples = 8;
// Frames a track must be alone and steady before its size is taken as one person's.
constexpr int kAloneFrames = 3;
constexpr double kSteady = 0.15;
// Pieces of one object: velocities within this fraction of its speed, or this many pixels a frame.
constexpr double kTogether = 0.3, kTogetherPx = 1.5;
// A blob this many times the single-person width may hold several side by side.
constexpr double kOversize = 1.8;
// A blob is a followed object when its box covers this much of the track's (moved on its velocity), and the
// track was at least this fraction of the blob's width.
constexpr double kSameObject = 0.5, kGrown = 0.75;
constexpr int kMaxSplit = 4;
// Pieces of at least this fraction of min_area_px are kept to join others.
constexpr double kPieceArea = 0.25;
// The body model: a box under this fraction of the body's height lost a part; heights kept, and needed.
constexpr double kPartial = 0.8;
constexpr size_t kBodyRing = 15, kBodyMinSamples = 3;
constexpr int kPartialRun = 25;  // frames seen shorter after which that is the body
// Fragments: the largest gap between pieces (of the taller piece's height), and the largest height of the
// whole, of its width: a person is at most about 4 times as tall as wide, two in file are more.
constexpr double kFragmentGap = 0.3, kFragmentOverlap = 0.6, kFragmentMaxAspect = 4.0, kFragmentMax = 1.35;

double cross(cv::Point2d a, cv::Point2d b) { return a.x * b.y - a.y * b.x; }

// Signed distance of p from the infinite line through a-b, pixels; > 0 on the "in" side.
double signed_distance(const LineConfig& l, cv::Point2d p) {
    const cv::Point2d a(l.from_px.x, l.from_px.y), b(l.to_px.x, l.to_px.y);
    return cross(b - a, p - a) / std::max(1e-9, cv::norm(b - a));
}

// Shadows are 127 in MOG2's mask and are dropped, except a shadow region that foreground mostly surrounds:
// in a grey scene, clothes a little darker than the floor (or than a person who passed there before) pass
// MOG2's shadow test, and a person would be only a rim. A cast shadow lies beside its object, touching it on
// one side. (Keeping also the shadow regions within the upright extent of the foreground they touch, to win a
// light shirt between a head and trousers, kept the foot shadows too and joined neighbours: worse counts on the
// real recordings.) Leaves 255 for foreground and 0 for the rest.
void keep_enclosed_shadows(cv::Mat& fg) {
    static const cv::Mat k3 = cv::getStructuringElement(cv::MORPH_RECT, {3, 3});
    const cv::Mat shadow = fg == 127, solid = fg == 255;
    cv::Mat labels;
    const int n = cv::connectedComponents(shadow, labels, 8, CV_32S);
    cv::Mat out = solid.clone();
    if (n > 1) {
        // Each shadow region's rim: the pixels next to it that are not shadow, labelled with its number.
        cv::Mat flabels, grown;
        labels.convertTo(flabels, CV_32F);
        cv::dilate(flabels, grown, k3);
        std::vector<int> rim(static_cast<size_t>(n), 0), rim_solid(static_cast<size_t>(n), 0);
        for (int y = 0; y < fg.rows; ++y) {
            const uchar* sh = shadow.ptr<uchar>(y);
            const uchar* so = solid.ptr<uchar>(y);
            const float* g = grown.ptr<float>(y);
            for (int x = 0; x < fg.cols; ++x) {
                if (sh[x] || g[x] < 1) continue;
                const auto l = static_cast<size_t>(g[x]);
                ++rim[l];
                if (so[x]) ++rim_solid[l];
            }
        }
        std::vector<uchar> keep(static_cast<size_t>(n), 0);
        for (size_t l = 1; l < keep.size(); ++l) keep[l] = rim[l] > 0 && 2 * rim_solid[l] >= rim[l];
        for (int y = 0; y < fg.rows; ++y) {
            const int* lab = labels.ptr<int>(y);
            uchar* o = out.ptr<uchar>(y);
            for (int x = 0; x < fg.cols; ++x)
                if (lab[x] > 0 && keep[static_cast<size_t>(lab[x])]) o[x] = 255;
        }
    }
    fg = out;
}

// The filled blob's pixels, at the processing scale.
std::vector<cv::Point> blob_pixels(const std::vector<cv::Point>& contour) {
    const cv::Rect b = cv::boundingRect(contour);
    cv::Mat mask = cv::Mat::zeros(b.size(), CV_8U);
    cv::drawContours(mask, std::vector<std::vector<cv::Point>>{contour}, 0, cv::Scalar(255), cv::FILLED,
                     cv::LINE_8, cv::noArray(), 0, -b.tl());
    std::vector<cv::Point> points;
    cv::findNonZero(mask, points);
    for (auto& p : points) p += b.tl();
    return points;
}

// Two boxes that are pieces of one upright object: one above the other, overlapping in x and close in y, and
// together not taller than a person is for their width, nor (where it is known, expected_h) than one person
// there. (A larger gap where the height is known, to join a head and trousers across a light shirt, joined
// neighbours as often: worse counts on the real recordings.)
bool pieces_of_one(const cv::Rect& a, const cv::Rect& b, double expected_h = 0) {
    const int overlap_x = std::min(a.x + a.width, b.x + b.width) - std::max(a.x, b.x);
    if (overlap_x < std::min(a.width, b.width) / 2) return false;
    const cv::Rect u = a | b;
    if (u.height > kFragmentMaxAspect * u.width) return false;
    const int gap_y = std::max(a.y, b.y) - std::min(a.y + a.height, b.y + b.height);
    // Pieces meet or leave a gap; two people who pass each other overlap.
    if (gap_y < -kFragmentOverlap * std::min(a.height, b.height)) return false;
    if (expected_h > 0 && u.height > kFragmentMax * expected_h) return false;
    return gap_y <= kFragmentGap * std::max(a.height, b.height);
}

cv::Point2d centre(const cv::Rect& r) { return {r.x + r.width / 2.0, r.y + r.height / 2.0}; }

double median(std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
    return v[v.size() / 2];
}

}  // namespace

bool segments_intersect(cv::Point2d p1, cv::Point2d p2, cv::Point2d q1, cv::Point2d q2) {
    const double d1 = cross(q2 - q1, p1 - q1), d2 = cross(q2 - q1, p2 - q1);
    const double d3 = cross(p2 - p1, q1 - p1), d4 = cross(p2 - p1, q2 - p1);
    return ((d1 > 0 && d2 < 0) || (d1 < 0 && d2 > 0)) && ((d3 > 0 && d4 < 0) || (d3 < 0 && d4 > 0));
}

SceneScale::SceneScale(int image_rows) : rows_(image_rows), bands_(kScaleBands) {}

void SceneScale::learn(const cv::Rect& bbox) {
    if (rows_ <= 0) return;
    const int b = std::clamp(static_cast<int>(centre(bbox).y * kScaleBands / rows_), 0, kScaleBands - 1);
    Band& band = bands_[static_cast<size_t>(b)];
    if (band.width.size() < kScaleRing) {
        band.width.push_back(bbox.width);
        band.height.push_back(bbox.height);
    } else {
        band.width[band.next] = bbox.width;
        band.height[band.next] = bbox.height;
        band.next = (band.next + 1) % kScaleRing;
    }
    ++samples_;
    dirty_ = true;
}

const std::vector<SceneScale::Known>& SceneScale::known() const {
    if (!dirty_) return known_;
    known_.clear();
    for (int b = 0; b < kScaleBands; ++b) {
        const Band& band = bands_[static_cast<size_t>(b)];
        if (band.width.size() < kScaleMinSamples) continue;
        known_.push_back({(b + 0.5) * rows_ / kScaleBands, {median(band.width), median(band.height)}});
    }
    dirty_ = false;
    return known_;
}

cv::Size2d SceneScale::expected(double row) const {
    // Bands with enough samples, by their centre row; between two of them linear, beyond the ends the nearest.
    const std::vector<Known>& known = this->known();
    if (known.empty()) return {};
    if (row <= known.front().row) return known.front().size;
    if (row >= known.back().row) return known.back().size;
    for (size_t k = 1; k < known.size(); ++k) {
        if (row > known[k].row) continue;
        const double a = (row - known[k - 1].row) / (known[k].row - known[k - 1].row);
        return {known[k - 1].size.width + a * (known[k].size.width - known[k - 1].size.width),
                known[k - 1].size.height + a * (known[k].size.height - known[k - 1].size.height)};
    }
    return known.back().size;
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

void MotionCounter::set_line(size_t k, PointPx from_px, PointPx to_px) {
    if (k >= lines_.size()) return;
    lines_[k].from_px = from_px;
    lines_[k].to_px = to_px;
    // Every track's side of the old line means nothing for the new one: each settles again before it counts,
    // so moving a line never counts the people it moves across.
    for (auto& t : tracks_)
        if (k < t.lines.size()) t.lines[k] = LineState{};
}

std::vector<MotionTrack> MotionCounter::tracks() const {
    std::vector<MotionTrack> out;
    for (const auto& t : tracks_)
        if (t.missed == 0) out.push_back({t.id, t.anchor, t.bbox, t.confirmed});
    return out;
}

MotionCounter::Blob MotionCounter::blob_from_points(const std::vector<cv::Point>& points) const {
    // points at the processing scale
    const double s = config_.scale;
    const cv::Rect b = cv::boundingRect(points);
    const cv::Rect full(static_cast<int>(b.x / s), static_cast<int>(b.y / s), static_cast<int>(b.width / s),
                        static_cast<int>(b.height / s));
    cv::Point2d mean(0, 0);
    for (const auto& p : points) mean += cv::Point2d(p.x, p.y);
    mean *= 1.0 / static_cast<double>(std::max<size_t>(1, points.size()));
    // The same point update() follows: the centroid's x, the middle of the box in y (the midpoint of head and
    // feet, which a light shirt or dark trousers do not pull as they pull a centroid).
    cv::Point2d anchor(mean.x / s, full.y + full.height / 2.0);
    if (config_.anchor_bottom) anchor = {full.x + full.width / 2.0, static_cast<double>(full.y + full.height)};
    return {anchor, full, points};
}

std::vector<MotionCounter::Blob> MotionCounter::find_blobs(const cv::Mat& bgr) {
    const double s = config_.scale;
    cv::Mat small, fg;
    if (s < 1.0) cv::resize(bgr, small, cv::Size(), s, s, cv::INTER_AREA);
    else small = bgr;
    mog2_->apply(small, fg, config_.learning_rate);
    keep_enclosed_shadows(fg);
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
        // The filled outer shape: holes in the mask do not move its centre. Pieces smaller than the smallest
        // object (a head, a pair of shoes) may still join one.
        if (cv::contourArea(c) < min_area * kPieceArea) continue;
        blobs.push_back(blob_from_points(blob_pixels(c)));
    }
    blobs = merge_fragments(std::move(blobs));
    blobs.erase(std::remove_if(blobs.begin(), blobs.end(),
                               [&](const Blob& b) { return static_cast<double>(b.pixels.size()) < min_area; }),
                blobs.end());
    return blobs;
}

std::vector<MotionCounter::Blob> MotionCounter::split(const Blob& blob, const std::vector<cv::Point2d>& seeds_px) const {
    // Each pixel to the nearest seed (full-resolution pixels), distances in units of a person's size so that a
    // tall, narrow person is not cut across.
    const double s = config_.scale;
    const cv::Size2d e = scale_model_.expected(centre(blob.bbox).y);
    const double ex = e.width > 0 ? e.width : 1.0, ey = e.height > 0 ? e.height : 1.0;
    std::vector<std::vector<cv::Point>> parts(seeds_px.size());
    for (const auto& p : blob.pixels) {
        const double x = p.x / s, y = p.y / s;
        size_t best = 0;
        double best_d = std::numeric_limits<double>::max();
        for (size_t k = 0; k < seeds_px.size(); ++k) {
            const double dx = (x - seeds_px[k].x) / ex, dy = (y - seeds_px[k].y) / ey;
            const double d = dx * dx + dy * dy;
            if (d < best_d) best_d = d, best = k;
        }
        parts[best].push_back(p);
    }
    std::vector<Blob> out;
    for (const auto& part : parts) out.push_back(part.empty() ? Blob{} : blob_from_points(part));
    return out;
}

std::vector<MotionCounter::Blob> MotionCounter::split_oversized(std::vector<Blob> blobs) const {
    if (scale_model_.samples() == 0) return blobs;
    const double s = config_.scale;
    std::vector<Blob> out;
    for (auto& b : blobs) {
        // Side by side only: people in file are told apart by their tracks (they share a blob), and the row
        // bands' heights are the noisier measure (a person is often seen without legs).
        const cv::Size2d e = scale_model_.expected(centre(b.bbox).y);
        const int n = e.width > 0 && b.bbox.width > kOversize * e.width
                          ? std::min(kMaxSplit, static_cast<int>(std::lround(b.bbox.width / e.width)))
                          : 1;
        // An object that was already this wide while followed alone is one large object (a box that comes
        // nearer grows at the same row), not a group.
        const bool one_object = std::any_of(tracks_.begin(), tracks_.end(), [&](const Track& t) {
            const cv::Rect moved = t.bbox + cv::Point(static_cast<int>(t.velocity.x), static_cast<int>(t.velocity.y));
            return t.confirmed && t.own_blob && t.missed == 0 && t.bbox.width >= kGrown * b.bbox.width &&
                   (moved & b.bbox).area() >= kSameObject * std::min(moved.area(), b.bbox.area());
        });
        if (n < 2 || one_object) {
            out.push_back(std::move(b));
            continue;
        }
        const std::vector<cv::Point>& points = b.pixels;
        if (points.size() < static_cast<size_t>(n) * 4) {
            out.push_back(std::move(b));
            continue;
        }
        // k-means on the pixels in units of a person's size; OpenCV's RNG seeded so that a recording gives the
        // same records every time.
        cv::Mat data(static_cast<int>(points.size()), 2, CV_32F);
        for (int i = 0; i < data.rows; ++i) {
            data.at<float>(i, 0) = static_cast<float>(points[static_cast<size_t>(i)].x / s / e.width);
            data.at<float>(i, 1) = static_cast<float>(points[static_cast<size_t>(i)].y / s / e.height);
        }
        const uint64 saved = cv::theRNG().state;
        cv::theRNG().state = 0x2545F4914F6CDD1DULL;
        cv::Mat labels;
        cv::kmeans(data, n, labels, cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 10, 0.01), 2,
                   cv::KMEANS_PP_CENTERS);
        cv::theRNG().state = saved;
        std::vector<std::vector<cv::Point>> parts(static_cast<size_t>(n));
        for (int i = 0; i < labels.rows; ++i) parts[static_cast<size_t>(labels.at<int>(i))].push_back(points[static_cast<size_t>(i)]);
        const double min_part = config_.min_area_px * s * s * 0.5;
        std::vector<Blob> kept;
        for (const auto& part : parts)
            if (static_cast<double>(part.size()) >= min_part) kept.push_back(blob_from_points(part));
        // A wide, sparse blob whose parts are all small is kept whole: a person must not vanish for a frame.
        if (kept.size() < 2) {
            out.push_back(std::move(b));
            continue;
        }
        for (auto& k : kept) out.push_back(std::move(k));
    }
    return out;
}

std::vector<MotionCounter::Blob> MotionCounter::merge_fragments(std::vector<Blob> blobs) const {
    // A person is often several blobs: a shirt and trousers split at the belt, a head above a coat the colour of
    // the floor. Pieces stacked one above the other, overlapping in x and close in y, are one object when
    // together they are not taller than one person (the scene's size where known).
    bool merged = true;
    while (merged) {
        merged = false;
        for (size_t i = 0; i < blobs.size() && !merged; ++i)
            for (size_t j = i + 1; j < blobs.size() && !merged; ++j) {
                // Two people in file are as upright as one: where the scene's size is known, the whole must not be
                // taller than one person there.
                if (!pieces_of_one(blobs[i].bbox, blobs[j].bbox)) continue;  // the cheap test first
                const cv::Rect u = blobs[i].bbox | blobs[j].bbox;
                if (!pieces_of_one(blobs[i].bbox, blobs[j].bbox, scale_model_.expected(centre(u).y).height)) continue;
                std::vector<cv::Point> pixels = std::move(blobs[i].pixels);
                pixels.insert(pixels.end(), blobs[j].pixels.begin(), blobs[j].pixels.end());
                blobs[i] = blob_from_points(pixels);
                blobs.erase(blobs.begin() + static_cast<long>(j));
                merged = true;
            }
    }
    return blobs;
}

double MotionCounter::band(size_t k, const Track&) const { return lines_[k].hysteresis_px; }

double MotionCounter::lines_band_max() const {
    double band = 0;
    for (const auto& l : lines_) band = std::max(band, l.hysteresis_px);
    return band;
}

void MotionCounter::commit(Track& t, size_t k, int side, cv::Point2d p) {
    LineState& ls = t.lines[k];
    if (side > 0) ++counts_[k].in;
    else ++counts_[k].out;
    events_.push_back({static_cast<int>(k), side > 0, t.id, ls.crossed_frame >= 0 ? ls.crossed_frame : index_});
    ls.side = side;
    ls.last_outside = p;  // the path back starts here: a quick return is a crossing too
    ls.pending = 0;
    ls.crossed_frame = -1;
}

void MotionCounter::observe(Track& t, cv::Point2d p, bool left_view) {
    for (size_t k = 0; k < lines_.size(); ++k) {
        LineState& ls = t.lines[k];
        const double d = signed_distance(lines_[k], p);
        const double bnd = band(k, t);
        const int across = d > 0 ? 1 : -1;
        // The first frame on the other side of the line itself is when it crossed (the truth's frame); back on its
        // own side, even inside the band, that was a dip, not the crossing.
        if (ls.side != 0 && across != ls.side && ls.crossed_frame < 0) ls.crossed_frame = index_;
        if (ls.side != 0 && across == ls.side) ls.crossed_frame = -1;
        if (std::abs(d) <= bnd) continue;  // inside the band: no decision
        const int side = across;
        if (ls.side == 0 || !t.confirmed) {
            // An unconfirmed track keeps its first side and where it had it, so that a crossing made while it
            // was being confirmed still counts once it is.
            if (ls.side == 0) ls.side = side, ls.last_outside = p;
            continue;
        }
        if (side == ls.side) {
            // Back on its side (or never left it): a wobble, not a passage.
            ls.last_outside = p;
            ls.pending = 0;
            ls.crossed_frame = -1;
            continue;
        }
        // Beyond the band on the other side; count only when its path crossed the segment itself, not the
        // line's extension beyond an end. Lines drawn to the image border should count objects that cross at
        // the border: extend the segment by the band so a path along the very edge still meets it.
        const cv::Point2d a(lines_[k].from_px.x, lines_[k].from_px.y), b(lines_[k].to_px.x, lines_[k].to_px.y);
        const cv::Point2d dir = (b - a) * (1.0 / std::max(1e-9, cv::norm(b - a)));
        if (!segments_intersect(ls.last_outside, p, a - dir * (bnd + 1), b + dir * (bnd + 1))) {
            // Round the end of the line: now on the other side without a crossing.
            ls.side = side;
            ls.last_outside = p;
            ls.pending = 0;
            ls.crossed_frame = -1;
            continue;
        }
        if (++ls.pending >= kSettleObservations || left_view) commit(t, k, side, p);
    }
}

bool MotionCounter::moving_together(const Track& a, const Track& b) {
    // Pieces of one object share its motion; two people who meet do not, even walking the same way. A track seen
    // once has no velocity yet: it is not known to move together with anything.
    if (a.seen <= 1 || b.seen <= 1) return false;
    const double speed = std::max(cv::norm(a.velocity), cv::norm(b.velocity));
    return cv::norm(a.velocity - b.velocity) <= std::max(kTogetherPx, kTogether * speed);
}

double MotionCounter::body_height(const Track& t) {
    if (t.heights.size() < kBodyMinSamples) return 0;
    std::vector<double> h(t.heights.begin(), t.heights.end());
    std::sort(h.begin(), h.end());
    return h[h.size() * 4 / 5];
}

void MotionCounter::update(Track& t, const Blob& b) {
    // The body: a person's height in the image changes slowly, so a box that is suddenly shorter lost a part
    // (legs the colour of the floor, a head cut by the border). The end that is where the track's motion puts
    // it is kept and the other is placed one body height away; a border-clipped end is never trusted.
    const cv::Rect& m = b.bbox;
    const bool clip_bottom = m.y + m.height >= frame_size_.height - 2, clip_top = m.y <= 1;
    const double h_body = body_height(t);
    cv::Rect body = m;
    const bool partial = h_body > 0 && m.height < kPartial * h_body;
    if (h_body > 0 && t.seen >= 2 && (partial || clip_bottom != clip_top)) {
        const double pred_top = t.body.y + t.velocity.y, pred_bottom = t.body.y + t.body.height + t.velocity.y;
        const bool keep_top = clip_bottom   ? true
                              : clip_top    ? false
                                            : std::abs(m.y - pred_top) <= std::abs(m.y + m.height - pred_bottom);
        const int h = std::max(m.height, static_cast<int>(std::lround(h_body)));
        body = keep_top ? cv::Rect(m.x, m.y, m.width, h) : cv::Rect(m.x, m.y + m.height - h, m.width, h);
    }
    // Seen shorter for long (a person walking away shrinks), the body is what is seen now.
    t.partial_run = partial && !clip_bottom && !clip_top ? t.partial_run + 1 : 0;
    if (t.partial_run > kPartialRun) {
        t.heights.clear();
        t.partial_run = 0;
    }
    if (!clip_bottom && !clip_top && (!partial || t.heights.empty())) {
        if (t.heights.size() < kBodyRing) t.heights.push_back(m.height);
        else t.heights[static_cast<size_t>(t.seen) % kBodyRing] = m.height;
    }
    cv::Point2d anchor(b.anchor.x, centre(body).y);
    if (config_.anchor_bottom) anchor = {m.x + m.width / 2.0, static_cast<double>(body.y + body.height)};
    const cv::Point2d v = anchor - t.anchor;
    t.velocity = t.seen == 1 ? v / (1.0 + t.missed) : 0.5 * t.velocity + 0.5 * v / (1.0 + t.missed);
    t.anchor = anchor;
    t.bbox = m;
    t.body = body;
    t.missed = 0;
    ++t.seen;
    if (!t.confirmed && t.seen >= config_.confirm_frames) t.confirmed = true;
    observe(t, t.anchor);
}

std::vector<LineReport> MotionCounter::process(const cv::Mat& bgr, int64_t frame_index) {
    ++frame_;
    index_ = frame_index >= 0 ? frame_index : frame_;
    if (frame_size_ != bgr.size()) {
        frame_size_ = bgr.size();
        scale_model_ = SceneScale(bgr.rows);
    }
    const cv::Rect frame_rect(0, 0, bgr.cols, bgr.rows);
    auto touches_border = [&](const cv::Rect& b) {
        return b.x <= 1 || b.y <= 1 || b.x + b.width >= bgr.cols - 1 || b.y + b.height >= bgr.rows - 1;
    };
    const std::vector<Blob> blobs = split_oversized(find_blobs(bgr));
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
    std::sort(pairs.begin(), pairs.end(),
              [](const Pair& a, const Pair& b) { return std::tie(a.d, a.t, a.b) < std::tie(b.d, b.t, b.b); });
    std::vector<bool> b_used(blobs.size(), false);
    std::vector<int> track_blob(tracks_.size(), -1);
    std::vector<std::vector<size_t>> claimants(blobs.size());
    for (const auto& p : pairs) {
        if (track_blob[p.t] >= 0 || b_used[p.b]) continue;
        b_used[p.b] = true;
        track_blob[p.t] = static_cast<int>(p.b);
        claimants[p.b].push_back(p.t);
    }
    // A confirmed track left without a blob whose prediction lies in a blob already taken has run into
    // someone: the two share that blob.
    for (size_t i = 0; i < tracks_.size(); ++i) {
        if (track_blob[i] >= 0 || !tracks_[i].confirmed) continue;
        // Where it is now: moved on its velocity for every frame it has been missed, and one more. A track
        // missed for longer, or gone out of view, has no say over a follower's blob.
        const Track& tr = tracks_[i];
        if (tr.missed > 1) continue;
        const cv::Point2d shift = tr.velocity * (tr.missed + 1.0);
        const cv::Rect pbox = tr.bbox + cv::Point(static_cast<int>(shift.x), static_cast<int>(shift.y));
        const cv::Point2d pc = centre(pbox);
        if (!frame_rect.contains(cv::Point(pc))) continue;
        for (size_t j = 0; j < blobs.size(); ++j) {
            if (!b_used[j]) continue;
            const cv::Rect& bb = blobs[j].bbox;
            const int mx = bb.width / 8, my = bb.height / 8;
            if (cv::Rect(bb.x - mx, bb.y - my, bb.width + 2 * mx, bb.height + 2 * my).contains(cv::Point(pc))) {
                claimants[j].push_back(i);
                track_blob[i] = static_cast<int>(j);
                break;
            }
        }
    }
    std::vector<bool> t_used(tracks_.size(), false);
    for (size_t j = 0; j < blobs.size(); ++j) {
        auto& cl = claimants[j];
        if (cl.empty()) continue;
        if (cl.size() == 1) {
            Track& t = tracks_[cl[0]];
            const double h_body = body_height(t);
            update(t, blobs[j]);
            t_used[cl[0]] = true;
            // Its size is one person's when it has been alone and steady for a few frames (its height as it has
            // been), clear of the border.
            const bool steady = !touches_border(blobs[j].bbox) && h_body > 0 &&
                                std::abs(blobs[j].bbox.height - h_body) <= kSteady * h_body;
            t.alone = steady ? t.alone + 1 : 0;
            t.own_blob = true;
            if (t.confirmed && t.alone >= kAloneFrames) scale_model_.learn(blobs[j].bbox);
            continue;
        }
        // Tracks that were pieces of one object (a shirt and its trousers, two halves of a box, followed apart)
        // and now share its blob become one: the one followed longest keeps its id, the other ends without a
        // count. Pieces move together and make up one object's size; two people who meet do not.
        std::vector<size_t> kept;
        // Side by side they are one object when the blob is no wider than one person there: a group is wider.
        const cv::Size2d e = scale_model_.expected(centre(blobs[j].bbox).y);
        const bool one_wide = e.width > 0 && blobs[j].bbox.width <= kOversize * e.width;
        for (size_t i : cl) {
            bool piece = false;
            for (size_t& k : kept)
                if ((pieces_of_one(tracks_[k].bbox, tracks_[i].bbox, e.height) &&
                     (moving_together(tracks_[k], tracks_[i]) || tracks_[k].seen <= 1 || tracks_[i].seen <= 1)) ||
                    (one_wide && moving_together(tracks_[k], tracks_[i]))) {
                    piece = true;
                    if (tracks_[i].seen > tracks_[k].seen) std::swap(k, i);
                    tracks_[i].missed = std::numeric_limits<int>::max() / 2;
                    tracks_[i].absorbed = true;
                    t_used[i] = true;
                    break;
                }
            if (!piece) kept.push_back(i);
        }
        if (kept.size() == 1) {
            update(tracks_[kept[0]], blobs[j]);
            t_used[kept[0]] = true;
            tracks_[kept[0]].alone = 0;
            tracks_[kept[0]].own_blob = true;
            continue;
        }
        cl = kept;
        std::vector<cv::Point2d> seeds;
        for (size_t i : cl) {
            const Track& t = tracks_[i];
            seeds.push_back(centre(t.bbox) + t.velocity * (t.missed + 1.0));
        }
        const std::vector<Blob> parts = split(blobs[j], seeds);
        for (size_t k = 0; k < cl.size(); ++k) {
            Track& t = tracks_[cl[k]];
            t.alone = 0;
            t.own_blob = false;
            // A sliver is no sighting: unseen this frame.
            if (static_cast<double>(parts[k].pixels.size()) < kPieceArea * config_.min_area_px * config_.scale * config_.scale)
                continue;
            update(t, parts[k]);
            t_used[cl[k]] = true;
        }
    }
    for (size_t i = 0; i < tracks_.size(); ++i) {
        if (t_used[i]) continue;
        Track& t = tracks_[i];
        ++t.missed;
        t.alone = 0;
        t.own_blob = false;
        t.anchor += t.velocity;  // bridge an occlusion on its velocity; counts only on seen positions...
        // ...except when it has just left the view: its blob was clipped by the border, so its centre never
        // reached a line along that border. Its position two frames on (outside) decides such a line.
        if (t.missed == 1 && t.confirmed && touches_border(t.bbox)) {
            const cv::Point2d beyond = t.anchor + t.velocity;
            if (!frame_rect.contains(cv::Point(static_cast<int>(beyond.x), static_cast<int>(beyond.y))))
                observe(t, beyond, true);
        }
    }
    // A track that is forgotten while its crossing was being settled made that crossing: it was seen beyond
    // the band on the new side and never came back.
    for (auto& t : tracks_) {
        if (t.missed <= config_.max_missed_frames || t.absorbed) continue;
        for (size_t k = 0; k < lines_.size(); ++k)
            if (t.lines[k].pending > 0) commit(t, k, -t.lines[k].side, t.anchor);
    }
    tracks_.erase(std::remove_if(tracks_.begin(), tracks_.end(),
                                 [&](const Track& t) {
                                     return t.missed > config_.max_missed_frames || (!t.confirmed && t.missed > 0);
                                 }),
                  tracks_.end());
    for (size_t j = 0; j < blobs.size(); ++j) {
        if (b_used[j]) continue;
        Track t{next_id_++, blobs[j].anchor, {0, 0}, blobs[j].bbox, 1, 0, blobs[j].bbox, {}, 0, config_.confirm_frames <= 1,
                false, true, 0, std::vector<LineState>(lines_.size())};
        const cv::Rect& bb = blobs[j].bbox;
        if (bb.y > 1 && bb.y + bb.height < bgr.rows - 2) t.heights.push_back(bb.height);
        for (auto& ls : t.lines) ls.last_outside = blobs[j].anchor;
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
