// Mono ranger. The papers' pipeline (median, Otsu, morphology, box) runs on a 1/4-scale image to find objects;
// each object is then measured at full resolution with sub-pixel edges on undistorted points, Z = L / w_norm.
#include "vision/mono_ranger.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

namespace ranged {

namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

// Half-width of the window around a binary edge over which the area method integrates the transition.
constexpr int kEdgeWindowPx = 4;

double median_of(std::vector<double> v) {
    if (v.empty()) return 0;
    const size_t mid = v.size() / 2;
    std::nth_element(v.begin(), v.begin() + static_cast<long>(mid), v.end());
    return v[mid];
}

// Mean of the middle half: robust to a few bad rows, and averages noise better than the median.
double trimmed_mean(std::vector<double> v) {
    if (v.empty()) return 0;
    std::sort(v.begin(), v.end());
    const size_t lo = v.size() / 4, hi = v.size() - v.size() / 4;
    double s = 0;
    for (size_t i = lo; i < hi; ++i) s += v[i];
    return s / static_cast<double>(hi - lo);
}

// Sub-pixel edge along one profile of colours (3 floats per sample), by the area method: with the object's
// colour o and the background's b, the covered fraction of sample i is s_i = (p_i - b).(o - b) / |o - b|^2;
// over a window that holds the whole transition, sum(s_i) equals the covered length, whatever the blur.
// `rising`: the object lies at higher indices. Returns the edge position in sample units.
std::optional<double> area_edge(const cv::Vec3f* p, int n, int edge, bool rising) {
    const int w = kEdgeWindowPx;
    const int a = edge - w, b = edge + w;  // integration window [a, b]
    if (a - 3 < 0 || b + 3 >= n) return std::nullopt;
    cv::Vec3f bg(0, 0, 0), ob(0, 0, 0);
    for (int k = 1; k <= 3; ++k) {
        bg += rising ? p[a - k] : p[b + k];
        ob += rising ? p[b + k] : p[a - k];
    }
    bg *= 1.0f / 3;
    ob *= 1.0f / 3;
    const cv::Vec3f d = ob - bg;
    const float dd = d.dot(d);
    if (dd < 400.f) return std::nullopt;  // under 20 levels of contrast the edge is not measurable
    double covered = 0;
    for (int i = a; i <= b; ++i) {
        double s = (p[i] - bg).dot(d) / dd;
        covered += std::clamp(s, -0.25, 1.25);
    }
    // Sample i spans [i - 0.5, i + 0.5]; a rising edge at e covers (b + 0.5 - e) of the window.
    return rising ? (b + 0.5 - covered) : (a - 0.5 + covered);
}

}  // namespace

MonoRanger::MonoRanger(std::vector<ObjectClass> classes) : classes_(std::move(classes)) {}

void MonoRanger::set_calibration(std::optional<MonoCalibration> calibration) { calibration_ = std::move(calibration); }

int MonoRanger::filter_lag_frames() const {
    int lag = 0;
    for (const auto& c : classes_) lag = std::max(lag, (c.filter_frames - 1) / 2);
    return lag;
}

void MonoRanger::class_mask(const ObjectClass& c, const cv::Mat& bgr, const cv::Mat& hsv, cv::Mat& mask) const {
    if (c.method == DetectMethod::Difference) {
        // The first paper: one colour channel minus grey, Otsu threshold; it adapts to exposure.
        cv::Mat grey, chan, diff;
        cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
        cv::extractChannel(bgr, chan, c.channel);
        cv::subtract(chan, grey, diff);
        cv::threshold(diff, mask, 0, 255, cv::THRESH_BINARY | cv::THRESH_OTSU);
        // Otsu always splits; a frame without the colour must not become an object.
        cv::Mat strong;
        cv::threshold(diff, strong, 30, 255, cv::THRESH_BINARY);
        cv::bitwise_and(mask, strong, mask);
        return;
    }
    auto range = [&](const std::array<int, 3>& lo, const std::array<int, 3>& hi, cv::Mat& out) {
        if (lo[0] <= hi[0]) {
            cv::inRange(hsv, cv::Scalar(lo[0], lo[1], lo[2]), cv::Scalar(hi[0], hi[1], hi[2]), out);
        } else {  // hue wraps through 0 (red)
            cv::Mat a, b;
            cv::inRange(hsv, cv::Scalar(lo[0], lo[1], lo[2]), cv::Scalar(179, hi[1], hi[2]), a);
            cv::inRange(hsv, cv::Scalar(0, lo[1], lo[2]), cv::Scalar(hi[0], hi[1], hi[2]), b);
            cv::bitwise_or(a, b, out);
        }
    };
    range(c.hsv_min, c.hsv_max, mask);
    for (const auto& r : c.extra_ranges) {
        cv::Mat more;
        range({r[0], r[1], r[2]}, {r[3], r[4], r[5]}, more);
        cv::bitwise_or(mask, more, mask);
    }
}

void MonoRanger::build_masks(const cv::Mat& small_bgr, const cv::Mat& small_hsv, std::vector<cv::Mat>& masks) const {
    masks.resize(classes_.size());
    static const cv::Mat kernel = cv::getStructuringElement(cv::MORPH_RECT, {3, 3});
    for (size_t i = 0; i < classes_.size(); ++i) {
        class_mask(classes_[i], small_bgr, small_hsv, masks[i]);
        // Opening removes isolated noise pixels (the papers' median + morphology, at 1/16 of the cost).
        cv::morphologyEx(masks[i], masks[i], cv::MORPH_OPEN, kernel);
    }
}

// Longest run of set pixels in a mask line over [lo, hi), bridging gaps of up to kGapPx: in dim light
// noise punches single-pixel holes into the object's mask, and specks beside it must not count.
static bool longest_run(const uchar* m, size_t stride, int lo, int hi, int& start, int& end) {
    constexpr int kGapPx = 3;
    int best = 0, run_start = -1, last_on = -1;
    start = end = -1;
    for (int i = lo; i < hi; ++i) {
        if (m[static_cast<size_t>(i) * stride] == 0) continue;
        if (run_start < 0 || i - last_on > kGapPx + 1) run_start = i;
        last_on = i;
        if (last_on - run_start + 1 > best) best = last_on - run_start + 1, start = run_start, end = last_on;
    }
    return best > 0;
}

std::optional<MonoRanger::Candidate> MonoRanger::measure(size_t ci, const cv::Mat& bgr, cv::Rect roi) const {
    const ObjectClass& c = classes_[ci];
    roi &= cv::Rect(0, 0, bgr.cols, bgr.rows);
    if (roi.width < 3 || roi.height < 3) return std::nullopt;
    const cv::Mat patch = bgr(roi);
    cv::Mat hsv, mask;
    if (c.method == DetectMethod::Hsv) cv::cvtColor(patch, hsv, cv::COLOR_BGR2HSV);
    class_mask(c, patch, hsv, mask);

    // The largest outer contour in the patch is the object.
    std::vector<std::vector<cv::Point>> contours;
    cv::findContours(mask, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
    int best = -1;
    double best_area = 0;
    for (size_t i = 0; i < contours.size(); ++i) {
        const double a = cv::contourArea(contours[i]);
        if (a > best_area) best_area = a, best = static_cast<int>(i);
    }
    if (best < 0 || best_area < c.min_area_px || best_area > c.max_area_px) return std::nullopt;
    const cv::Rect box = cv::boundingRect(contours[static_cast<size_t>(best)]);

    Candidate cand;
    cand.class_index = ci;
    cand.bbox = box + roi.tl();
    const bool touch_x = cand.bbox.x <= 0 || cand.bbox.x + cand.bbox.width >= bgr.cols;
    const bool touch_y = cand.bbox.y <= 0 || cand.bbox.y + cand.bbox.height >= bgr.rows;
    cand.cut_off = (c.dimension == Dimension::Width && touch_x) || (c.dimension == Dimension::Height && touch_y) ||
                   (c.dimension == Dimension::Max && (touch_x || touch_y));
    if (!calibration_) return cand;

    // Edge pairs across the middle three fifths of the object (corners are rounded by blur), at most 48.
    std::vector<cv::Vec3f> line;
    auto edges_along = [&](bool horizontal, std::vector<cv::Point2d>& first, std::vector<cv::Point2d>& second) {
        const int extent = horizontal ? box.height : box.width;
        const int lo = (horizontal ? box.y : box.x) + extent / 5;
        const int hi = (horizontal ? box.y : box.x) + extent - extent / 5;
        const int step = std::max(1, (hi - lo) / 48);
        const int len = horizontal ? patch.cols : patch.rows;
        line.assign(static_cast<size_t>(len), cv::Vec3f());
        for (int k = lo; k < hi; k += step) {
            int start = -1, end = -1;
            const bool found = horizontal ? longest_run(mask.ptr<uchar>(k), 1, box.x, box.x + box.width, start, end)
                                          : longest_run(mask.ptr<uchar>(0) + k, mask.step, box.y,
                                                        box.y + box.height, start, end);
            if (!found) continue;
            // Only the samples around the two edges are converted to float.
            auto load = [&](int from, int to) {
                for (int i = std::max(0, from); i <= std::min(len - 1, to); ++i) {
                    const cv::Vec3b& p = horizontal ? patch.at<cv::Vec3b>(k, i) : patch.at<cv::Vec3b>(i, k);
                    line[static_cast<size_t>(i)] = cv::Vec3f(p[0], p[1], p[2]);
                }
            };
            const int reach = kEdgeWindowPx + 3;
            load(start - reach, start + reach);
            load(end - reach, end + reach);
            auto e1 = area_edge(line.data(), len, start, true);
            auto e2 = area_edge(line.data(), len, end, false);
            if (!e1 || !e2) continue;
            if (horizontal) {
                first.emplace_back(*e1 + roi.x, k + roi.y);
                second.emplace_back(*e2 + roi.x, k + roi.y);
            } else {
                first.emplace_back(k + roi.x, *e1 + roi.y);
                second.emplace_back(k + roi.x, *e2 + roi.y);
            }
        }
    };
    double sd_norm = 0;
    auto extent_norm = [&](bool horizontal) -> std::optional<double> {
        std::vector<cv::Point2d> a, b;
        edges_along(horizontal, a, b);
        if (a.size() < 3) return std::nullopt;
        std::vector<cv::Point2d> ua, ub;
        cv::undistortPoints(a, ua, calibration_->camera_matrix, calibration_->distortion_coefficients);
        cv::undistortPoints(b, ub, calibration_->camera_matrix, calibration_->distortion_coefficients);
        std::vector<double> w(ua.size());
        for (size_t i = 0; i < ua.size(); ++i) w[i] = horizontal ? ub[i].x - ua[i].x : ub[i].y - ua[i].y;
        const double m = trimmed_mean(w);
        double var = 0;
        for (double x : w) var += (x - m) * (x - m);
        sd_norm = std::sqrt(var / static_cast<double>(std::max<size_t>(1, w.size() - 1)) / static_cast<double>(w.size()));
        return m > 0 ? std::optional<double>(m) : std::nullopt;
    };
    std::optional<double> ext;
    if (c.dimension == Dimension::Width) {
        ext = extent_norm(true);
    } else if (c.dimension == Dimension::Height) {
        ext = extent_norm(false);
    } else {
        auto w = extent_norm(true), h = extent_norm(false);
        if (w && h) ext = std::max(*w, *h);
        else ext = w ? w : h;
    }
    // A fronto-parallel object of size L at depth Z spans L / Z in normalized image coordinates.
    if (ext) {
        cand.raw_m = c.size_m / *ext;
        cand.extent_px = *ext * calibration_->fx();
        cand.extent_sd_px = sd_norm * calibration_->fx();
    }
    return cand;
}

std::vector<ObjectReport> MonoRanger::track(std::vector<Candidate>& cands) {
    for (auto& t : tracks_) ++t.missed;
    std::vector<ObjectReport> out;
    std::vector<bool> used(tracks_.size(), false);
    for (auto& cand : cands) {
        const cv::Point2d centre(cand.bbox.x + cand.bbox.width / 2.0, cand.bbox.y + cand.bbox.height / 2.0);
        const double gate = std::max(cand.bbox.width, cand.bbox.height);
        int best = -1;
        double best_d = gate;
        for (size_t i = 0; i < tracks_.size(); ++i) {
            if (used[i] || tracks_[i].class_index != cand.class_index) continue;
            const double d = cv::norm(tracks_[i].centre - centre);
            if (d < best_d) best_d = d, best = static_cast<int>(i);
        }
        if (best < 0) {
            tracks_.push_back({next_id_++, cand.class_index, centre, {}, 0});
            used.push_back(true);
            best = static_cast<int>(tracks_.size() - 1);
        }
        Track& t = tracks_[static_cast<size_t>(best)];
        used[static_cast<size_t>(best)] = true;
        t.centre = centre;
        t.missed = 0;
        ObjectReport r;
        r.id = t.id;
        r.class_name = classes_[cand.class_index].name;
        r.bbox = cand.bbox;
        r.cut_off = cand.cut_off;
        r.extent_px = cand.extent_px;
        r.extent_sd_px = cand.extent_sd_px;
        if (cand.raw_m) {
            t.history_m.push_back(*cand.raw_m);
            while (static_cast<int>(t.history_m.size()) > classes_[cand.class_index].filter_frames) t.history_m.pop_front();
            r.distance_m = median_of({t.history_m.begin(), t.history_m.end()});
        } else {
            t.history_m.clear();
        }
        out.push_back(r);
    }
    // A track unseen for two frames is gone: its filter must not mix in a different object later.
    tracks_.erase(std::remove_if(tracks_.begin(), tracks_.end(), [](const Track& t) { return t.missed > 2; }),
                  tracks_.end());
    std::sort(out.begin(), out.end(), [](const ObjectReport& a, const ObjectReport& b) {
        const double da = a.distance_m.value_or(1e9), db = b.distance_m.value_or(1e9);
        return da < db;
    });
    return out;
}

std::vector<ObjectReport> MonoRanger::process(const cv::Mat& bgr, MonoTimings* timings) {
    const auto t0 = Clock::now();
    scale_ = bgr.cols >= 1600 ? 8 : 4;
    cv::Mat small, small_hsv;
    // Bilinear at 1/4 samples 2x2 of every 4x4 block: a tenth of INTER_AREA's cost, and enough to find blobs.
    cv::resize(bgr, small, cv::Size(bgr.cols / scale_, bgr.rows / scale_), 0, 0, cv::INTER_LINEAR);
    bool need_hsv = false;
    for (const auto& c : classes_) need_hsv = need_hsv || c.method == DetectMethod::Hsv;
    if (need_hsv) cv::cvtColor(small, small_hsv, cv::COLOR_BGR2HSV);
    std::vector<cv::Mat> masks;
    build_masks(small, small_hsv, masks);

    struct Blob {
        size_t ci;
        cv::Rect roi;
        int area;
    };
    std::vector<Blob> blobs;
    const int s2 = scale_ * scale_;
    for (size_t ci = 0; ci < classes_.size(); ++ci) {
        std::vector<std::vector<cv::Point>> contours;
        cv::findContours(masks[ci], contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
        std::vector<Blob> found;
        for (const auto& ct : contours) {
            const cv::Rect b = cv::boundingRect(ct);
            const int area = std::max(static_cast<int>(cv::contourArea(ct)), b.area() / 2) * s2;
            // The small image underestimates thin objects: accept down to half the minimum, measure decides.
            if (area * 2 < classes_[ci].min_area_px || area > classes_[ci].max_area_px * 2) continue;
            const int margin = 2 * scale_ + kEdgeWindowPx + 4;
            found.push_back({ci, cv::Rect(b.x * scale_ - margin, b.y * scale_ - margin, b.width * scale_ + 2 * margin,
                                          b.height * scale_ + 2 * margin),
                             area});
        }
        std::sort(found.begin(), found.end(), [](const Blob& a, const Blob& b) { return a.area > b.area; });
        if (static_cast<int>(found.size()) > classes_[ci].max_count) found.resize(static_cast<size_t>(classes_[ci].max_count));
        blobs.insert(blobs.end(), found.begin(), found.end());
    }
    const auto t1 = Clock::now();
    std::vector<Candidate> cands;
    for (const auto& b : blobs)
        if (auto c = measure(b.ci, bgr, b.roi)) cands.push_back(*c);
    auto out = track(cands);
    if (timings) {
        timings->detect_ms = std::chrono::duration<double, std::milli>(t1 - t0).count();
        timings->measure_ms = ms_since(t1);
    }
    return out;
}

}  // namespace ranged
