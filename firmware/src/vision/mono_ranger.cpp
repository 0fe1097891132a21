// Mono ranger. The papers' pipeline (median, Otsu, morphology, box) runs on a 1/4-scale image to find objects;
// each object is then measured at full resolution with sub-pixel edges on undistorted points, Z = L / w_norm.
#include "vision/mono_ranger.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "common/region.hpp"
#include "vision/edge_outline.hpp"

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
// `min_contrast`: the least |o - b| in levels at which the edge is measured.
std::optional<double> area_edge(const cv::Vec3f* p, int n, int edge, bool rising, double min_contrast) {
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
    // Under the frame's least measurable contrast (a multiple of its noise) the edge is not measured.
    if (static_cast<double>(dd) < min_contrast * min_contrast) return std::nullopt;
    double covered = 0;
    for (int i = a; i <= b; ++i) {
        double s = (p[i] - bg).dot(d) / dd;
        covered += std::clamp(s, -0.25, 1.25);
    }
    // Sample i spans [i - 0.5, i + 0.5]; a rising edge at e covers (b + 0.5 - e) of the window.
    return rising ? (b + 0.5 - covered) : (a - 0.5 + covered);
}

// Sub-pixel edge along one profile by the gradient's peak: the local maximum of |d colour / d sample| nearest
// `near` (within 4 samples), refined by a parabola through it and its neighbours. Method edges knows neither the
// object's colour nor which side is the object, so the area method cannot be used; the gradient's peak is the
// edge of a symmetrically blurred step. The step across the peak (3 samples each way) must reach `min_contrast`.
std::optional<double> gradient_edge(const cv::Vec3f* p, int n, int near, double min_contrast) {
    constexpr int kSearch = 4;
    // In colour: |p(i + 1) - p(i - 1)| / 2 over the three channels (a red box on grey-green has its edge in red).
    auto step = [&](int a, int b) { return static_cast<double>(cv::norm(p[b] - p[a])); };
    auto grad = [&](int i) { return step(i - 1, i + 1) / 2; };
    if (near - kSearch - 4 < 0 || near + kSearch + 4 >= n) return std::nullopt;
    int best = -1;
    for (int i = near - kSearch; i <= near + kSearch; ++i) {
        const double g = grad(i);
        if (g < grad(i - 1) || g < grad(i + 1)) continue;  // not a local maximum
        if (step(i - 3, i + 3) < min_contrast) continue;
        if (best < 0 || std::abs(i - near) < std::abs(best - near)) best = i;
    }
    if (best < 0) return std::nullopt;
    const double gm = grad(best - 1), g0 = grad(best), gp = grad(best + 1);
    const double den = gm - 2 * g0 + gp;
    const double off = den < 0 ? std::clamp(0.5 * (gm - gp) / den, -0.5, 0.5) : 0.0;
    return best + off;
}

}  // namespace

namespace {

// Markers at least this wide (full-resolution pixels) are found on the half-resolution image: its cells are then
// 4 px or more, which the detector reads as well as at full resolution (the corners are refined at full
// resolution either way).
constexpr double kHalfScaleMinSidePx = 48;
// Smaller (farther) markers are looked for at full resolution around where they were in the last frame, and in
// the whole frame every this many frames: a new far marker is found within that many frames, a near one at once.
constexpr uint64_t kFullSearchEveryFrames = 4;

// The mean of a quad's four sides, pixels.
double mean_side_px(const std::array<cv::Point2f, 4>& c) {
    double s = 0;
    for (size_t k = 0; k < 4; ++k) s += cv::norm(c[(k + 1) % 4] - c[k]) / 4;
    return s;
}

}  // namespace

MonoRanger::MonoRanger(std::vector<ObjectClass> classes) : classes_(std::move(classes)) {
    for (const auto& c : classes_) {
        if (c.method != DetectMethod::Marker) {
            finders_.emplace_back();
            continue;
        }
        const MarkerDictionary* d = find_marker_dictionary(c.marker_dictionary);
        if (!d) throw std::invalid_argument("object." + c.name + ".marker_dictionary: unknown dictionary " + c.marker_dictionary);
        finders_.push_back(std::make_unique<MarkerFinder>(*d));
    }
}

MonoRanger::~MonoRanger() = default;
MonoRanger::MonoRanger(MonoRanger&&) noexcept = default;

void MonoRanger::set_calibration(std::optional<MonoCalibration> calibration) { calibration_ = std::move(calibration); }

int MonoRanger::filter_lag_frames() const {
    int lag = 0;
    for (const auto& c : classes_) {
        // A marker too small for the half-resolution search is found by the full search, every few frames.
        const int search = c.method == DetectMethod::Marker ? static_cast<int>(kFullSearchEveryFrames) - 1 : 0;
        lag = std::max(lag, (c.filter_frames - 1) / 2 + search);
    }
    return lag;
}

void hsv_range_mask(const cv::Mat& hsv, const std::array<int, 3>& lo, const std::array<int, 3>& hi, cv::Mat& out) {
    if (lo[0] <= hi[0]) {
        cv::inRange(hsv, cv::Scalar(lo[0], lo[1], lo[2]), cv::Scalar(hi[0], hi[1], hi[2]), out);
    } else {  // hue wraps through 0 (red)
        cv::Mat a, b;
        cv::inRange(hsv, cv::Scalar(lo[0], lo[1], lo[2]), cv::Scalar(179, hi[1], hi[2]), a);
        cv::inRange(hsv, cv::Scalar(0, lo[1], lo[2]), cv::Scalar(hi[0], hi[1], hi[2]), b);
        cv::bitwise_or(a, b, out);
    }
}

namespace {

// Classes found by their pattern (find_markers) or their outline (find_edges), not by a colour mask.
bool found_without_colour(const ObjectClass& c) {
    return c.method == DetectMethod::Marker || c.method == DetectMethod::Edges;
}

}  // namespace

void MonoRanger::class_mask(const ObjectClass& c, const cv::Mat& bgr, const cv::Mat& hsv, cv::Mat& mask) const {
    if (found_without_colour(c)) {
        mask = cv::Mat::zeros(bgr.size(), CV_8U);
        return;
    }
    if (c.method == DetectMethod::Difference) {
        // The first paper: one colour channel minus grey, Otsu threshold; it adapts to exposure.
        cv::Mat grey, chan, diff;
        cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
        cv::extractChannel(bgr, chan, c.channel);
        cv::subtract(chan, grey, diff);
        cv::threshold(diff, mask, 0, 255, cv::THRESH_BINARY | cv::THRESH_OTSU);
        // Otsu always splits; a frame without the colour must not become an object. The floor follows the
        // frame's own light and noise (measure_levels), so a dim scene is not blind.
        cv::Mat strong;
        cv::threshold(diff, strong, levels_.diff_floor, 255, cv::THRESH_BINARY);
        cv::bitwise_and(mask, strong, mask);
        return;
    }
    hsv_range_mask(hsv, c.hsv_min, c.hsv_max, mask);
    for (const auto& r : c.extra_ranges) {
        cv::Mat more;
        hsv_range_mask(hsv, {r[0], r[1], r[2]}, {r[3], r[4], r[5]}, more);
        cv::bitwise_or(mask, more, mask);
    }
}

void MonoRanger::build_masks(const cv::Mat& small_bgr, const cv::Mat& small_hsv, std::vector<cv::Mat>& masks) const {
    masks.resize(classes_.size());
    static const cv::Mat kernel = cv::getStructuringElement(cv::MORPH_RECT, {3, 3});
    for (size_t i = 0; i < classes_.size(); ++i) {
        if (found_without_colour(classes_[i])) continue;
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

namespace {

// The outline's own axes: `u` the one nearer the image's horizontal (pointing right), `v` across it (pointing
// down), and the outline's extent along each from `centre`. A turned object is measured along these, not
// along image rows.
struct OutlineAxes {
    cv::Point2d centre, u, v;
    double u_lo = 0, u_hi = 0, v_lo = 0, v_hi = 0;
    double u_extent() const { return u_hi - u_lo; }
    double v_extent() const { return v_hi - v_lo; }
};

OutlineAxes outline_axes(const std::vector<cv::Point>& outline) {
    const cv::RotatedRect rr = cv::minAreaRect(outline);
    const double a = static_cast<double>(rr.angle) * CV_PI / 180.0;
    cv::Point2d u(std::cos(a), std::sin(a)), v(-std::sin(a), std::cos(a));
    if (std::abs(u.x) < std::abs(u.y)) std::swap(u, v);
    if (u.x < 0) u = -u;
    if (v.y < 0) v = -v;
    OutlineAxes ax;
    ax.centre = rr.center;
    // Within 1.5 degrees of the image's axes an outline is measured along whole pixel rows and columns: the
    // samples are then the pixels themselves, not interpolations between them.
    if (std::abs(u.y) < std::sin(1.5 * CV_PI / 180.0)) {
        u = {1, 0}, v = {0, 1};
        ax.centre = {std::round(rr.center.x), std::round(rr.center.y)};
    }
    ax.u = u, ax.v = v;
    ax.u_lo = ax.v_lo = 1e9, ax.u_hi = ax.v_hi = -1e9;
    for (const auto& p : outline) {
        const cv::Point2d d = cv::Point2d(p) - ax.centre;
        const double t = d.dot(u), s = d.dot(v);
        ax.u_lo = std::min(ax.u_lo, t), ax.u_hi = std::max(ax.u_hi, t);
        ax.v_lo = std::min(ax.v_lo, s), ax.v_hi = std::max(ax.v_hi, s);
    }
    return ax;
}

}  // namespace

// The shape check of a class with a shape: the outline's fill of its minimum-area rectangle (a rectangle fills
// it, an ellipse fills pi/4 of it), its solidity (area over convex hull: notches and bites lower it) and, with
// other_size_m, its aspect within 30 %.
bool MonoRanger::shape_fits(const ObjectClass& c, const std::vector<cv::Point>& outline) const {
    if (outline.size() < 3) return false;
    const double area = cv::contourArea(outline);
    const cv::RotatedRect rr = cv::minAreaRect(outline);
    const double rect_area = static_cast<double>(rr.size.width) * static_cast<double>(rr.size.height);
    std::vector<cv::Point> hull;
    cv::convexHull(outline, hull);
    const double hull_area = cv::contourArea(hull);
    if (rect_area <= 0 || hull_area <= 0) return false;
    const double fill = area / rect_area, solidity = area / hull_area;
    if (solidity < 0.9) return false;
    if (c.shape == ObjectShape::Rectangle && fill < 0.85) return false;
    if (c.shape == ObjectShape::Ellipse && (fill < 0.68 || fill > 0.88)) return false;
    if (c.other_size_m) {
        const double lo = std::min<double>(rr.size.width, rr.size.height), hi = std::max<double>(rr.size.width, rr.size.height);
        const double want = std::max(c.size_m, *c.other_size_m) / std::min(c.size_m, *c.other_size_m);
        if (lo <= 0 || std::abs(std::log(hi / lo / want)) > std::log(1.3)) return false;
    }
    return true;
}

// Parts the class's mask along the strong edges inside it (Canny, thresholds from the frame's noise) and
// returns the largest part's outline that has the class's shape. Each part's outline is filled, so print
// inside the object (whose edges the cut follows too) does not part the object itself.
std::optional<std::vector<cv::Point>> MonoRanger::part_with_shape(const ObjectClass& c, const cv::Mat& patch,
                                                                  const cv::Mat& mask) const {
    cv::Mat grey, edges;
    cv::cvtColor(patch, grey, cv::COLOR_BGR2GRAY);
    const double high = std::max(40.0, 12 * levels_.noise_sd);
    cv::Canny(grey, edges, high / 2, high);
    cv::dilate(edges, edges, cv::getStructuringElement(cv::MORPH_RECT, {3, 3}));
    cv::Mat parted = mask & ~edges;
    std::vector<std::vector<cv::Point>> parts;
    cv::findContours(parted, parts, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
    std::sort(parts.begin(), parts.end(), [](const auto& a, const auto& b) { return cv::contourArea(a) > cv::contourArea(b); });
    for (auto& p : parts) {
        const double a = cv::contourArea(p);
        if (a < c.min_area_px) break;
        if (a > c.max_area_px) continue;
        // The cut took about 1.5 px off every side the edge ran along: grow the part back into the mask.
        cv::Mat one = cv::Mat::zeros(mask.size(), CV_8U);
        cv::drawContours(one, std::vector<std::vector<cv::Point>>{p}, 0, cv::Scalar(255), cv::FILLED);
        cv::dilate(one, one, cv::getStructuringElement(cv::MORPH_RECT, {5, 5}));
        one &= mask;  // regrown only into the class's colour: the cut's own pixels
        std::vector<std::vector<cv::Point>> grown;
        cv::findContours(one, grown, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
        if (grown.empty()) continue;
        auto& g = *std::max_element(grown.begin(), grown.end(),
                                    [](const auto& x, const auto& y) { return cv::contourArea(x) < cv::contourArea(y); });
        if (shape_fits(c, g)) return std::move(g);
    }
    return std::nullopt;
}

std::optional<MonoRanger::Candidate> MonoRanger::measure(size_t ci, const cv::Mat& bgr, cv::Rect roi) const {
    const ObjectClass& c = classes_[ci];
    const cv::Rect image(0, 0, bgr.cols, bgr.rows);
    roi &= image;
    if (roi.width < 3 || roi.height < 3) return std::nullopt;
    cv::Mat patch, hsv, mask;
    std::vector<std::vector<cv::Point>> contours;
    int best = -1;
    // The largest outer contour in the patch is the object. The coarse blob may be only a part of it (print
    // across the object splits the 1/4-scale mask): an outline that runs into the patch's edge grows the patch
    // to hold it, three times at most.
    for (int grow = 0;; ++grow) {
        patch = bgr(roi);
        if (c.method == DetectMethod::Hsv) cv::cvtColor(patch, hsv, cv::COLOR_BGR2HSV);
        class_mask(c, patch, hsv, mask);
        contours.clear();
        cv::findContours(mask, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
        best = -1;
        double best_area = 0;
        for (size_t i = 0; i < contours.size(); ++i) {
            const double a = cv::contourArea(contours[i]);
            if (a > best_area) best_area = a, best = static_cast<int>(i);
        }
        if (best < 0 || best_area < c.min_area_px || best_area > c.max_area_px) return std::nullopt;
        const cv::Rect b = cv::boundingRect(contours[static_cast<size_t>(best)]) + roi.tl();
        const bool left = b.x <= roi.x && roi.x > 0, top = b.y <= roi.y && roi.y > 0;
        const bool right = b.br().x >= roi.br().x && roi.br().x < bgr.cols;
        const bool bottom = b.br().y >= roi.br().y && roi.br().y < bgr.rows;
        if (!(left || top || right || bottom) || grow == 3) break;
        // Beyond the patch's edge the outline may run on as far again as it is seen (a part of a third of the
        // object grows to the whole in two steps).
        const int margin = kEdgeWindowPx + 8;
        const int gx = std::max(margin, b.width), gy = std::max(margin, b.height);
        cv::Rect grown(b.x - (left ? gx : margin), b.y - (top ? gy : margin), 0, 0);
        grown.width = b.br().x + (right ? gx : margin) - grown.x;
        grown.height = b.br().y + (bottom ? gy : margin) - grown.y;
        grown = (grown | roi) & image;
        if (grown == roi) break;
        roi = grown;
    }
    std::vector<cv::Point> outline = std::move(contours[static_cast<size_t>(best)]);
    if (c.shape != ObjectShape::Any && !shape_fits(c, outline)) {
        // The class's colour but not its shape: the object with something of its colour beside it, parted by
        // a strong edge, or not the object at all. The largest part that has the shape is the object.
        auto part = part_with_shape(c, patch, mask);
        if (!part) return std::nullopt;
        outline = std::move(*part);
    }
    return measure_outline(ci, patch, roi.tl(), outline, mask, image, 0, EdgeLocator::Area);
}

std::optional<MonoRanger::Candidate> MonoRanger::measure_outline(size_t ci, const cv::Mat& patch, cv::Point patch_tl,
                                                                 const std::vector<cv::Point>& outline,
                                                                 const cv::Mat& mask, cv::Rect searched,
                                                                 int border_px, EdgeLocator locator) const {
    const ObjectClass& c = classes_[ci];
    const cv::Rect box = cv::boundingRect(outline);

    Candidate cand;
    cand.class_index = ci;
    cand.bbox = box + patch_tl;
    const bool touch_x = cand.bbox.x <= searched.x + border_px || cand.bbox.br().x >= searched.br().x - border_px;
    const bool touch_y = cand.bbox.y <= searched.y + border_px || cand.bbox.br().y >= searched.br().y - border_px;
    // With other_size_m either side may be the one measured, so any border cuts it.
    cand.cut_off = (c.dimension == Dimension::Width && touch_x) || (c.dimension == Dimension::Height && touch_y) ||
                   ((c.dimension == Dimension::Max || c.other_size_m) && (touch_x || touch_y));
    if (!calibration_) return cand;

    // The object is its outer outline, filled: print, labels, logos and highlights inside it cut the colour
    // mask's rows, but they are not edges of the object.
    cv::Mat filled = cv::Mat::zeros(mask.size(), CV_8U);
    cv::drawContours(filled, std::vector<std::vector<cv::Point>>{outline}, 0, cv::Scalar(255), cv::FILLED);
    const OutlineAxes ax = outline_axes(outline);

    // Edge pairs along `a` on lines across the middle three fifths of the other extent (corners are rounded by
    // blur), at most 48 lines. Each line is sampled one pixel apart, the colours bilinearly, the filled outline
    // by nearest neighbour; its first and last samples inside the outline seed the sub-pixel area edges.
    double sd_norm = 0;
    auto extent_norm = [&](bool along_u) -> std::optional<double> {
        const cv::Point2d a = along_u ? ax.u : ax.v, b = along_u ? ax.v : ax.u;
        const double t_lo = along_u ? ax.u_lo : ax.v_lo, t_hi = along_u ? ax.u_hi : ax.v_hi;
        const double s_lo = along_u ? ax.v_lo : ax.u_lo, s_hi = along_u ? ax.v_hi : ax.u_hi;
        const double span = s_hi - s_lo;
        const double lo = s_lo + span / 5, hi = s_hi - span / 5;
        const double step = std::max(1.0, (hi - lo) / 48);
        const int margin = kEdgeWindowPx + 5;
        const int t0 = static_cast<int>(std::floor(t_lo)) - margin;
        const int len = static_cast<int>(std::ceil(t_hi)) + margin - t0 + 1;
        std::vector<double> offsets;
        for (double s = lo; s < hi; s += step) offsets.push_back(std::round(s));
        if (offsets.size() < 3 || len < 2 * margin) return std::nullopt;
        cv::Mat map(static_cast<int>(offsets.size()), len, CV_32FC2);
        for (int r = 0; r < map.rows; ++r) {
            auto* m = map.ptr<cv::Vec2f>(r);
            for (int i = 0; i < len; ++i) {
                const cv::Point2d p = ax.centre + (t0 + i) * a + offsets[static_cast<size_t>(r)] * b;
                m[i] = cv::Vec2f(static_cast<float>(p.x), static_cast<float>(p.y));
            }
        }
        // Sampled from the 8-bit patch and converted only along the lines: on whole pixels (an outline along the
        // image's axes) the samples are the pixels themselves; between them the rounding (sd 0.3 levels) is far
        // under the sensor's noise.
        cv::Mat colours8, colours, inside, own;
        cv::remap(patch, colours8, map, cv::noArray(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
        colours8.convertTo(colours, CV_32FC3);
        cv::remap(filled, inside, map, cv::noArray(), cv::INTER_NEAREST, cv::BORDER_CONSTANT, cv::Scalar(0));
        cv::remap(mask, own, map, cv::noArray(), cv::INTER_NEAREST, cv::BORDER_CONSTANT, cv::Scalar(0));
        // The area method takes the object's colour from the samples just inside the edge and the background's
        // from those just outside: a line where print comes that near the edge, or something else lies just
        // outside, would bias it, so it is left out (one stray sample of noise is allowed on each side).
        constexpr int kReach = kEdgeWindowPx + 3;
        auto count_set = [&](const uchar* m, int from, int to) {
            int n = 0;
            for (int i = std::max(0, from); i <= std::min(len - 1, to); ++i) n += m[i] != 0;
            return n;
        };
        std::vector<cv::Point2d> first, second;
        for (int r = 0; r < map.rows; ++r) {
            int start = -1, end = -1;
            const uchar* in = inside.ptr<uchar>(r);
            if (!longest_run(in, 1, 0, len, start, end) || end - start < 2 * kReach) continue;
            const uchar* o = own.ptr<uchar>(r);
            if (count_set(o, start + 1, start + kReach) < kReach - 1 || count_set(o, end - kReach, end - 1) < kReach - 1 ||
                count_set(o, start - kReach, start - 2) > 1 || count_set(o, end + 2, end + kReach) > 1)
                continue;
            const auto* line = colours.ptr<cv::Vec3f>(r);
            const bool by_area = locator == EdgeLocator::Area;
            auto e1 = by_area ? area_edge(line, len, start, true, levels_.contrast_min)
                              : gradient_edge(line, len, start + 1, levels_.contrast_min);
            auto e2 = by_area ? area_edge(line, len, end, false, levels_.contrast_min)
                              : gradient_edge(line, len, end - 1, levels_.contrast_min);
            if (!e1 || !e2) continue;
            const cv::Point2d base = ax.centre + offsets[static_cast<size_t>(r)] * b + cv::Point2d(patch_tl);
            first.push_back(base + (t0 + *e1) * a);
            second.push_back(base + (t0 + *e2) * a);
        }
        if (first.size() < 3) return std::nullopt;
        std::vector<cv::Point2d> ua, ub;
        cv::undistortPoints(first, ua, calibration_->camera_matrix, calibration_->distortion_coefficients);
        cv::undistortPoints(second, ub, calibration_->camera_matrix, calibration_->distortion_coefficients);
        std::vector<double> w(ua.size());
        for (size_t i = 0; i < ua.size(); ++i) w[i] = cv::norm(ub[i] - ua[i]);
        const double m = trimmed_mean(w);
        double var = 0;
        for (double x : w) var += (x - m) * (x - m);
        sd_norm = std::sqrt(var / static_cast<double>(std::max<size_t>(1, w.size() - 1)) / static_cast<double>(w.size()));
        return m > 0 ? std::optional<double>(m) : std::nullopt;
    };
    // Which side is size_m: with the other side known, the one whose ratio to the other matches the class's
    // (a square's sides are told apart by nothing, so then the dimension decides); else the dimension.
    Dimension dim = c.dimension;
    if (c.other_size_m && std::abs(std::log(c.size_m / *c.other_size_m)) > 0.1 && ax.u_extent() > 0 &&
        ax.v_extent() > 0) {
        const double want = std::log(c.size_m / *c.other_size_m);
        const double seen = std::log(ax.u_extent() / ax.v_extent());
        dim = std::abs(seen - want) <= std::abs(-seen - want) ? Dimension::Width : Dimension::Height;
    }
    std::optional<double> ext;
    if (dim == Dimension::Width) {
        ext = extent_norm(true);
    } else if (dim == Dimension::Height) {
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

namespace {

// A marker's four corners refined from its sides: along each side, between a sixth and five sixths of it, the
// edge is found on short profiles across it (where the grey crosses halfway between the black border's level and
// the white margin's, interpolated); the points are undistorted and a line fitted to each side; neighbouring
// sides meet at the corners, returned undistorted (normalized coordinates). Uses the whole length of every
// side rather than the few pixels round a corner that cornerSubPix sees, which biases an L-shaped corner
// inward. `cell_px`: the marker's cell, which bounds the profile (inside the black border, outside in the
// white margin, at least one cell wide on a printed marker). Empty when a side has too few edge points.
//
// Where the white is clipped (an overexposed frame: the white reads 255 whatever its true level), a pixel half
// covered by black reads white, so every black-white edge moves toward the black by the same amount and the
// marker looks smaller. The black border's outer edge moves in and its inner edge (seen where a white code cell
// lies inside it) moves out by as much, so the line halfway between them stays put: then the sides are fitted to
// those midpoints, the middle of the border, a square of (cells - 1) / cells of the marker's side (`scale`).
struct RefinedCorners {
    std::array<cv::Point2d, 4> corners;  // undistorted, normalized coordinates
    double scale = 1;                    // the corners' square over the marker's side
};
std::optional<RefinedCorners> refine_marker_corners(const cv::Mat& grey, const std::array<cv::Point2f, 4>& c,
                                                    int side_cells, const MonoCalibration& cal) {
    const double cell_px = mean_side_px(c) / side_cells;
    const double reach = std::clamp(0.5 * cell_px, 1.5, 6.0);
    constexpr double kStepPx = 0.25;
    const double inward = reach + 1.6 * cell_px;  // to beyond the border's inner edge
    const int j_edge = static_cast<int>(std::round(inward / kStepPx));
    const int n_t = j_edge + static_cast<int>(std::round(reach / kStepPx)) + 1;
    std::vector<float> whites;
    std::array<std::vector<cv::Point2f>, 4> outer, middle;
    cv::Point2f centre(0, 0);
    for (const auto& p : c) centre += p * 0.25f;
    std::array<cv::Vec4d, 4> lines{};
    for (size_t k = 0; k < 4; ++k) {
        const cv::Point2d a = c[k], b = c[(k + 1) % 4];
        const double len = cv::norm(b - a);
        if (len < 8) return std::nullopt;
        const cv::Point2d t = (b - a) / len;
        cv::Point2d n(-t.y, t.x);
        if (n.dot(cv::Point2d(centre) - a) > 0) n = -n;  // pointing out of the marker
        const int n_s = std::clamp(static_cast<int>(len * 2 / 3), 6, 200);
        cv::Mat map(n_s, n_t, CV_32FC2);
        for (int i = 0; i < n_s; ++i) {
            const cv::Point2d p = a + (len * (1.0 / 6 + (4.0 / 6) * (i + 0.5) / n_s)) * t;
            auto* m = map.ptr<cv::Vec2f>(i);
            for (int j = 0; j < n_t; ++j) {
                const cv::Point2d q = p + (-inward + j * kStepPx) * n;
                m[j] = cv::Vec2f(static_cast<float>(q.x), static_cast<float>(q.y));
            }
        }
        cv::Mat prof;
        cv::remap(grey, prof, map, cv::noArray(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
        prof.convertTo(prof, CV_32F);
        std::vector<cv::Point2f>& pts = outer[k];
        const int ends = std::max(1, static_cast<int>(0.5 / kStepPx));
        for (int i = 0; i < n_s; ++i) {
            const float* v = prof.ptr<float>(i);
            // The black border's level just inside the edge (reach in), the white margin's at the profile's end.
            const int j_dark = j_edge - static_cast<int>(std::round(reach / kStepPx));
            float dark = 0, bright = 0;
            for (int j = 0; j < ends; ++j) dark += v[j_dark + j], bright += v[n_t - 1 - j];
            dark /= static_cast<float>(ends), bright /= static_cast<float>(ends);
            if (bright - dark < 8) continue;
            const float mid = (dark + bright) / 2;
            // The crossing nearest the detector's edge, within reach of it.
            double best = 1e9;
            for (int j = j_dark; j + 1 < n_t; ++j) {
                if ((v[j] < mid) == (v[j + 1] < mid)) continue;
                const double x = j + static_cast<double>((mid - v[j]) / (v[j + 1] - v[j]));
                if (std::abs(x - j_edge) < std::abs(best - j_edge)) best = x;
            }
            if (best > 1e8) continue;
            const cv::Point2d q(map.at<cv::Vec2f>(i, 0)[0], map.at<cv::Vec2f>(i, 0)[1]);
            pts.emplace_back(q + best * kStepPx * n);
            whites.push_back(bright);
            // The border's inner edge: going inward from the outer edge, the first rise back above halfway, half a
            // cell to one and a half cells in (only where a white code cell lies inside the border).
            const int j_lo = static_cast<int>(std::floor(best - 1.5 * cell_px / kStepPx));
            const int j_hi = static_cast<int>(std::ceil(best - 0.5 * cell_px / kStepPx));
            for (int j = std::min(j_hi, j_dark); j - 1 >= std::max(0, j_lo); --j) {
                if ((v[j] < mid) == (v[j - 1] < mid)) continue;
                const double x = j - static_cast<double>((mid - v[j]) / (v[j - 1] - v[j]));
                middle[k].emplace_back(q + (best + x) / 2 * kStepPx * n);
                break;
            }
        }
        if (pts.size() < 4) return std::nullopt;
    }
    std::nth_element(whites.begin(), whites.begin() + static_cast<long>(whites.size() / 2), whites.end());
    const bool clipped = whites[whites.size() / 2] >= 250 &&
                         std::all_of(middle.begin(), middle.end(), [](const auto& m) { return m.size() >= 3; });
    RefinedCorners out;
    out.scale = clipped ? (side_cells - 1.0) / side_cells : 1.0;
    for (size_t k = 0; k < 4; ++k) {
        std::vector<cv::Point2f> und;
        cv::undistortPoints(outer[k], und, cal.camera_matrix, cal.distortion_coefficients);
        cv::Vec4f line;
        cv::fitLine(und, line, cv::DIST_HUBER, 0, 1e-7, 1e-7);
        lines[k] = cv::Vec4d(line[0], line[1], line[2], line[3]);
        if (!clipped) continue;
        // The middle of the border runs along its outer edge (the two edges of a strip one cell wide are parallel
        // to well under a pixel), so the outer line is moved onto it by the midpoints' median offset: a side may
        // have one white code cell inside it, too short to fit a direction to.
        std::vector<cv::Point2f> mid_und;
        cv::undistortPoints(middle[k], mid_und, cal.camera_matrix, cal.distortion_coefficients);
        std::vector<double> offsets;
        const cv::Point2d dir(lines[k][0], lines[k][1]), at(lines[k][2], lines[k][3]);
        const cv::Point2d nrm(-dir.y, dir.x);
        for (const auto& m : mid_und) offsets.push_back((cv::Point2d(m) - at).dot(nrm));
        const double off = median_of(offsets);
        lines[k][2] += off * nrm.x, lines[k][3] += off * nrm.y;
    }
    // Corner k is where side k - 1 (from corner k - 1) meets side k.
    for (size_t k = 0; k < 4; ++k) {
        const cv::Vec4d& l1 = lines[(k + 3) % 4];
        const cv::Vec4d& l2 = lines[k];
        const double det = l1[0] * (-l2[1]) - l1[1] * (-l2[0]);
        if (std::abs(det) < 1e-6) return std::nullopt;
        const double dx = l2[2] - l1[2], dy = l2[3] - l1[3];
        const double s = (dx * (-l2[1]) - dy * (-l2[0])) / det;
        out.corners[k] = {l1[2] + s * l1[0], l1[3] + s * l1[1]};
    }
    return out;
}

}  // namespace

// Markers are found on the grey image (search_markers: at half resolution, and at full resolution where they are
// small; the 1/4-scale image of the colour classes would lose their cells). Each dictionary is searched once per
// frame, whichever classes use it.
void MonoRanger::find_markers(const cv::Mat& bgr, std::vector<Candidate>& cands) {
    cv::Mat grey;
    std::vector<std::pair<std::string, std::vector<MarkerSighting>>> seen;
    for (size_t ci = 0; ci < classes_.size(); ++ci) {
        const ObjectClass& c = classes_[ci];
        if (!finders_[ci]) continue;
        if (grey.empty()) cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
        auto it = std::find_if(seen.begin(), seen.end(), [&](const auto& s) { return s.first == c.marker_dictionary; });
        if (it == seen.end()) {
            seen.emplace_back(c.marker_dictionary, search_markers(*finders_[ci], c.marker_dictionary, grey));
            it = seen.end() - 1;
        }
        std::vector<Candidate> mine;
        for (const auto& sighting : it->second) {
            if (c.marker_id && sighting.id != *c.marker_id) continue;
            auto cand = measure_marker(ci, sighting, grey);
            if (cand && box_in_region(c.region_px, cand->bbox)) mine.push_back(*cand);
        }
        // The largest first, as for blobs: max_count keeps the nearest-looking.
        std::sort(mine.begin(), mine.end(), [](const Candidate& a, const Candidate& b) { return a.bbox.area() > b.bbox.area(); });
        if (static_cast<int>(mine.size()) > c.max_count) mine.resize(static_cast<size_t>(c.max_count));
        cands.insert(cands.end(), mine.begin(), mine.end());
    }
}


// The full-resolution detector costs about 14 ms a frame at 640x480 with Debian's OpenCV 4.6 on a cluttered
// scene (far over a Pi's budget); the half-resolution image costs a quarter of that and finds every marker wide
// enough to matter nearby. Far markers are kept from the last frame's places and a full search every few frames.
std::vector<MarkerSighting> MonoRanger::search_markers(const MarkerFinder& finder, const std::string& dictionary,
                                                       const cv::Mat& grey) {
    auto last = std::find_if(last_markers_.begin(), last_markers_.end(), [&](const auto& l) { return l.first == dictionary; });
    if (last == last_markers_.end()) {
        last_markers_.emplace_back(dictionary, std::vector<MarkerSighting>{});
        last = last_markers_.end() - 1;
    }
    std::vector<MarkerSighting> found;
    auto add = [&](const MarkerSighting& m) {
        const cv::Point2f c = (m.corners[0] + m.corners[2]) * 0.5f;
        for (const auto& f : found)
            if (f.id == m.id && cv::norm((f.corners[0] + f.corners[2]) * 0.5f - c) < mean_side_px(f.corners) / 2) return;
        found.push_back(m);
    };
    const bool full = marker_frames_ % kFullSearchEveryFrames == 0 || grey.cols < 320;
    if (full) {
        for (const auto& m : finder.find(grey)) add(m);
    } else {
        cv::Mat half;
        cv::resize(grey, half, cv::Size(grey.cols / 2, grey.rows / 2), 0, 0, cv::INTER_AREA);
        for (auto m : finder.find(half)) {
            // Pixel centres: full-resolution x = 2 x_half + 0.5.
            for (auto& p : m.corners) p = p * 2.0f + cv::Point2f(0.5f, 0.5f);
            if (mean_side_px(m.corners) >= kHalfScaleMinSidePx) add(m);
        }
        const cv::Rect image(0, 0, grey.cols, grey.rows);
        for (const auto& was : last->second) {
            if (mean_side_px(was.corners) >= kHalfScaleMinSidePx) continue;
            std::vector<cv::Point2f> pts(was.corners.begin(), was.corners.end());
            const cv::Rect b = cv::boundingRect(pts);
            const int margin = std::max(16, std::max(b.width, b.height));
            const cv::Rect roi = cv::Rect(b.x - margin, b.y - margin, b.width + 2 * margin, b.height + 2 * margin) & image;
            if (roi.width < 16 || roi.height < 16) continue;
            for (auto m : finder.find(grey(roi))) {
                for (auto& p : m.corners) p += cv::Point2f(static_cast<float>(roi.x), static_cast<float>(roi.y));
                add(m);
            }
        }
    }
    last->second = found;
    return found;
}

// A marker's distance from its pose: solvePnP's IPPE_SQUARE solves the square's pose in closed form from its four
// corners (undistorted with the calibration); of its two solutions the one that reprojects better is taken. The
// distance is the depth (Z) of the marker's centre, as for every other object.
std::optional<MonoRanger::Candidate> MonoRanger::measure_marker(size_t ci, const MarkerSighting& m, const cv::Mat& grey) const {
    const cv::Size image = grey.size();
    const ObjectClass& c = classes_[ci];
    std::vector<cv::Point2f> corners(m.corners.begin(), m.corners.end());
    Candidate cand;
    cand.class_index = ci;
    cand.marker_id = m.id;
    const cv::Rect box = cv::boundingRect(corners);
    cand.bbox = box & cv::Rect(0, 0, image.width, image.height);
    const double area = cv::contourArea(corners);
    if (area < c.min_area_px || area > c.max_area_px) return std::nullopt;
    cand.cut_off = box.x <= 0 || box.y <= 0 || box.br().x >= image.width || box.br().y >= image.height;
    if (!calibration_) return cand;
    // The code's cells and the black border's, across the marker.
    const int cells = finders_[ci]->dictionary().bits + 2;
    const auto refined = refine_marker_corners(grey, m.corners, cells, *calibration_);
    // Doubles throughout: solvePnPGeneric gives its reprojection errors in the points' depth.
    const double h = c.size_m / 2 * (refined ? refined->scale : 1.0);
    const std::vector<cv::Point3d> square = {{-h, h, 0}, {h, h, 0}, {h, -h, 0}, {-h, -h, 0}};
    std::vector<cv::Mat> rvecs, tvecs;
    cv::Mat errors;
    try {
        if (refined) {  // already undistorted: the identity camera
            std::vector<cv::Point2d> und(refined->corners.begin(), refined->corners.end());
            cv::solvePnPGeneric(square, und, cv::Mat::eye(3, 3, CV_64F), cv::noArray(), rvecs, tvecs, false,
                                cv::SOLVEPNP_IPPE_SQUARE, cv::noArray(), cv::noArray(), errors);
        } else {
            const std::vector<cv::Point2d> raw(corners.begin(), corners.end());
            cv::solvePnPGeneric(square, raw, calibration_->camera_matrix, calibration_->distortion_coefficients,
                                rvecs, tvecs, false, cv::SOLVEPNP_IPPE_SQUARE, cv::noArray(), cv::noArray(), errors);
        }
    } catch (const cv::Exception&) {
        return cand;  // a degenerate quad (corners in a line): seen, not ranged
    }
    if (tvecs.empty()) return cand;
    size_t best = 0;
    if (errors.depth() == CV_64F && errors.total() >= tvecs.size())
        for (size_t i = 1; i < tvecs.size(); ++i)
            if (errors.at<double>(static_cast<int>(i)) < errors.at<double>(static_cast<int>(best))) best = i;
    const double z = tvecs[best].at<double>(2);
    if (!(z > 0)) return cand;
    cand.raw_m = z;
    // The side in undistorted pixels, the mean of the four: what the record's extent_px says for other classes.
    std::vector<cv::Point2f> und;
    cv::undistortPoints(corners, und, calibration_->camera_matrix, calibration_->distortion_coefficients);
    double side = 0;
    for (size_t k = 0; k < 4; ++k) side += cv::norm(und[(k + 1) % 4] - und[k]);
    cand.extent_px = side / 4 * calibration_->fx();
    return cand;
}

void MonoRanger::find_edges(const cv::Mat& bgr, std::vector<Candidate>& cands) const {
    const cv::Rect image(0, 0, bgr.cols, bgr.rows);
    for (size_t ci = 0; ci < classes_.size(); ++ci) {
        const ObjectClass& c = classes_[ci];
        if (c.method != DetectMethod::Edges) continue;
        // Only the region's box is searched: edges elsewhere can neither be the object nor join its outline.
        const cv::Rect roi = region_box(c.region_px, image);
        if (roi.width < 16 || roi.height < 16) continue;
        EdgeOutlineParams params;
        // A step at the least measurable contrast makes a Sobel L1 magnitude of about four times it.
        params.min_high = 4 * levels_.contrast_min;
        // More outlines than max_count are asked for: some may be dropped below (no measurable sides).
        params.max_outlines = static_cast<size_t>(4 * c.max_count);
        // A region 960 pixels wide or more is searched at half resolution (Sobel and Canny in colour cost about
        // 4 ms per 100,000 pixels here); its outlines are then good to a pixel or two, and their sides are
        // measured at full resolution (measure_outline searches 4 pixels either side). Below that, a half
        // resolution merges a thin frame round an object with what lies beyond it.
        const int scale = roi.width >= 960 ? 2 : 1;
        cv::Mat search = bgr(roi);
        if (scale > 1) cv::resize(search, search, cv::Size(roi.width / scale, roi.height / scale), 0, 0, cv::INTER_AREA);
        params.min_area_px = static_cast<double>(c.min_area_px) / (scale * scale);
        params.max_area_px = static_cast<double>(c.max_area_px) / (scale * scale);
        auto in_region = [&](const std::vector<cv::Point>& o) {
            const cv::Rect b = cv::boundingRect(o);
            return box_in_region(c.region_px, cv::Rect(b.x * scale, b.y * scale, b.width * scale, b.height * scale) + roi.tl());
        };
        auto outlines = edge_outlines(search, params,
                                      [&](const std::vector<cv::Point>& o) { return in_region(o) && shape_fits(c, o); });
        for (auto& o : outlines)
            for (auto& p : o) p = p * scale + cv::Point(scale / 2, scale / 2);
        // No edges are seen in the search image's outermost 3 pixels (edge_outlines): an outline there was cut by
        // the searched area's edge.
        const int border_px = 4 * scale + 1;
        std::vector<Candidate> mine;
        for (const auto& o : outlines) {
            const cv::Rect b = cv::boundingRect(o) + roi.tl();
            // An outline that runs along three or four sides of the searched area is that area's own border (a
            // letterbox, the sensor's dark edge rows) closed against the image's edge: the frame, not an object.
            const int sides = (b.x <= roi.x + border_px) + (b.y <= roi.y + border_px) +
                              (b.br().x >= roi.br().x - border_px) + (b.br().y >= roi.br().y - border_px);
            if (sides >= 3) continue;
            const int margin = kEdgeWindowPx + 8;
            const cv::Rect pr = cv::Rect(b.x - margin, b.y - margin, b.width + 2 * margin, b.height + 2 * margin) & image;
            std::vector<cv::Point> shifted(o.size());
            const cv::Point shift = roi.tl() - pr.tl();
            for (size_t k = 0; k < o.size(); ++k) shifted[k] = o[k] + shift;
            cv::Mat filled = cv::Mat::zeros(pr.size(), CV_8U);
            cv::drawContours(filled, std::vector<std::vector<cv::Point>>{shifted}, 0, cv::Scalar(255), cv::FILLED);
            auto cand = measure_outline(ci, bgr(pr), pr.tl(), shifted, filled, roi, border_px, EdgeLocator::Gradient);
            // Calibrated, an outline whose sides could not be measured is no object: nothing but its edges says
            // it is one (a speck of texture closes a small rectangle too). One cut off by the searched area's edge
            // is kept unmeasured: it may be near, and a zone takes a cut-off object as in it. So a cut-off outline
            // must be at least 24 px a side (the least a whole one's sides are measured at, with their edge
            // windows): clutter along the image's edge closes small rectangles there, and each would hold a
            // stop zone (on the real hallway recording, a dozen a second at its top edge).
            if (!cand) continue;
            const bool big = std::min(b.width, b.height) >= 24;
            if (cand->cut_off ? big : (!calibration_ || cand->raw_m)) mine.push_back(*cand);
        }
        // The largest first, as for blobs: max_count keeps the nearest-looking.
        std::sort(mine.begin(), mine.end(), [](const Candidate& a, const Candidate& b) { return a.bbox.area() > b.bbox.area(); });
        if (static_cast<int>(mine.size()) > c.max_count) mine.resize(static_cast<size_t>(c.max_count));
        cands.insert(cands.end(), mine.begin(), mine.end());
    }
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
            if (used[i] || tracks_[i].class_index != cand.class_index || tracks_[i].marker_id != cand.marker_id) continue;
            const double d = cv::norm(tracks_[i].centre - centre);
            if (d < best_d) best_d = d, best = static_cast<int>(i);
        }
        if (best < 0) {
            tracks_.push_back({next_id_++, cand.class_index, cand.marker_id, centre, {}, 0});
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
        r.marker_id = cand.marker_id;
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

namespace {

// The value under which `fraction` of a 256-bin histogram's samples lie.
int percentile(const std::array<int, 256>& hist, double fraction) {
    long total = 0;
    for (int h : hist) total += h;
    const double want = fraction * static_cast<double>(total);
    long seen = 0;
    for (int v = 0; v < 256; ++v) {
        seen += hist[static_cast<size_t>(v)];
        if (static_cast<double>(seen) >= want) return v;
    }
    return 255;
}

}  // namespace

void MonoRanger::measure_levels(const cv::Mat& bgr, const cv::Mat& small) {
    // Noise from the median absolute difference of adjacent green samples on every 8th row: for Gaussian noise
    // of sd s that median is 0.954 s. Texture and edges raise it a little, which errs toward a higher floor.
    std::array<int, 256> diffs{};
    for (int y = 0; y < bgr.rows; y += 8) {
        const auto* row = bgr.ptr<cv::Vec3b>(y);
        for (int x = 0; x + 1 < bgr.cols; x += 2) ++diffs[static_cast<size_t>(std::abs(row[x][1] - row[x + 1][1]))];
    }
    long total = 0;
    for (int h : diffs) total += h;
    const double half = static_cast<double>(total) / 2;
    // The median of integer differences, interpolated within its bin (bin k spans k - 0.5 to k + 0.5).
    double median = 0;
    long below = 0;
    for (int k = 0; k < 256 && total > 0; ++k) {
        const long h = diffs[static_cast<size_t>(k)];
        if (static_cast<double>(below + h) >= half) {
            const double lo = k == 0 ? 0.0 : k - 0.5, width = k == 0 ? 0.5 : 1.0;
            median = lo + width * (half - static_cast<double>(below)) / static_cast<double>(std::max(1L, h));
            break;
        }
        below += h;
    }
    levels_.noise_sd = median / 0.954;
    std::array<int, 256> grey{}, value{};
    std::array<std::array<int, 256>, 3> channel{};
    long white = 0, samples = 0;
    // Every other pixel of every other row: 1/64 of the frame's pixels is plenty for percentiles.
    for (int y = 0; y < small.rows; y += 2) {
        const auto* row = small.ptr<cv::Vec3b>(y);
        for (int x = 0; x < small.cols; x += 2, ++samples) {
            const cv::Vec3b& p = row[x];
            ++grey[static_cast<size_t>((p[0] * 29 + p[1] * 150 + p[2] * 77) >> 8)];
            ++value[std::max({p[0], p[1], p[2]})];
            for (size_t k = 0; k < 3; ++k) ++channel[k][p[static_cast<int>(k)]];
            if (std::min({p[0], p[1], p[2]}) >= 250) ++white;
        }
    }
    levels_.grey_span = percentile(grey, 0.99) - percentile(grey, 0.01);
    // The brightest 0.1 %: about 300 pixels of a 640x480 frame, a patch of 17 x 17, the least that is seen.
    levels_.value_top = percentile(value, 0.999);
    for (size_t k = 0; k < 3; ++k) levels_.channel_top[k] = percentile(channel[k], 0.999);
    levels_.white_fraction = static_cast<double>(white) / static_cast<double>(std::max(1L, samples));
    // A colour's excess over grey scales with the light: the first paper's floor of 30 levels holds for a
    // frame whose bright surfaces reach 200, and falls with the light, but never under five noise sds.
    const double bright = percentile(grey, 0.95);
    levels_.diff_floor = std::max({6.0, 5 * levels_.noise_sd, 30 * std::min(1.0, bright / 200)});
    // At four noise sds an edge's area sum is off by under a pixel on one line, and the trimmed mean over
    // the lines takes that down to a tenth; lower, background texture starts to pass for the object's edge.
    levels_.contrast_min = std::max(8.0, 4 * levels_.noise_sd);
}

// A class is not visible when nothing in this frame's light could pass its thresholds: too dark (even the
// brightest surfaces could not reach them), too bright (the frame is blown out to white, where colours are
// lost) or too flat (no picture at all). Measured on the 1/4-scale image, by measure_levels.
std::string MonoRanger::visibility(const ObjectClass& c) const {
    const Levels& l = levels_;
    const std::string name = "class '" + c.name + "': ";
    if (c.method == DetectMethod::Marker || c.method == DetectMethod::Edges) {
        // A marker is black on white and an outline is edges: they need light and dark told apart, not a colour.
        const bool marker = c.method == DetectMethod::Marker;
        if (l.white_fraction > 0.9)
            return name + "too bright: " + std::to_string(static_cast<int>(std::lround(100 * l.white_fraction))) +
                   " % of the frame is blown out to white, where " +
                   (marker ? "a marker's black cells are lost" : "an object's edges are lost");
        if (l.grey_span < 3)
            return name + "too flat: the frame's grey levels span " + std::to_string(l.grey_span) +
                   " (1st to 99th percentile): no picture; fogged, covered or a constant frame";
        if (l.value_top < 4 * l.contrast_min)
            return name + "too dark: the brightest 0.1 % of the frame is at " + std::to_string(l.value_top) +
                   (marker ? ", too near the noise to tell a marker's white from its black"
                           : ", too near the noise for an object's edges to be measured");
        return {};
    }
    const bool needs_colour = c.method == DetectMethod::Difference || c.hsv_min[1] > 0;
    if (needs_colour && l.white_fraction > 0.5)
        return name + "too bright: " + std::to_string(static_cast<int>(std::lround(100 * l.white_fraction))) +
               " % of the frame is blown out to white, where colours are lost";
    if (c.method == DetectMethod::Difference) {
        // A saturated colour stands out from grey by at most 0.7 of its channel (pure red: R - 0.3 R).
        const int top = l.channel_top[static_cast<size_t>(c.channel)];
        if (0.7 * top < l.diff_floor) {
            static const char* kChannel[] = {"blue", "green", "red"};
            return name + "too dark: the brightest 0.1 % of the frame's " + kChannel[c.channel] + " channel is at " +
                   std::to_string(top) + ", so a " + kChannel[c.channel] + " object could stand out from grey by " +
                   cv::format("%.0f", 0.7 * top) + " levels at most, under the detection floor of " +
                   cv::format("%.0f", l.diff_floor);
        }
    } else {
        int v_min = c.hsv_min[2];
        for (const auto& r : c.extra_ranges) v_min = std::min(v_min, r[2]);
        const int top = l.value_top;
        if (top < v_min)
            return name + "too dark: the brightest 0.1 % of the frame has V " + std::to_string(top) +
                   ", under the class's least V of " + std::to_string(v_min);
    }
    // A plain wall with sensor noise spans several levels and an object would stand out on it; a frame that
    // spans under 3 levels carries no picture at all (a uniform field, a constant frame).
    if (l.grey_span < 3)
        return name + "too flat: the frame's grey levels span " + std::to_string(l.grey_span) +
               " (1st to 99th percentile): no picture; fogged, covered or a constant frame";
    return {};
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
    measure_levels(bgr, small);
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
        if (masks[ci].empty()) continue;  // a marker or edges class: found without a colour mask
        std::vector<std::vector<cv::Point>> contours;
        cv::findContours(masks[ci], contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
        std::vector<Blob> found;
        for (const auto& ct : contours) {
            const cv::Rect b = cv::boundingRect(ct);
            const int area = std::max(static_cast<int>(cv::contourArea(ct)), b.area() / 2) * s2;
            // The small image underestimates thin objects: accept down to half the minimum, measure decides.
            if (area * 2 < classes_[ci].min_area_px || area > classes_[ci].max_area_px * 2) continue;
            // A class with a region looks only there (a blob counts when its box overlaps it, as for a zone).
            if (!box_in_region(classes_[ci].region_px, cv::Rect(b.x * scale_, b.y * scale_, b.width * scale_,
                                                                 b.height * scale_)))
                continue;
            const int margin = 2 * scale_ + kEdgeWindowPx + 4;
            found.push_back({ci, cv::Rect(b.x * scale_ - margin, b.y * scale_ - margin, b.width * scale_ + 2 * margin,
                                          b.height * scale_ + 2 * margin),
                             area});
        }
        std::sort(found.begin(), found.end(), [](const Blob& a, const Blob& b) { return a.area > b.area; });
        if (static_cast<int>(found.size()) > classes_[ci].max_count) found.resize(static_cast<size_t>(classes_[ci].max_count));
        blobs.insert(blobs.end(), found.begin(), found.end());
    }
    // A class with a blob in this frame is seen, whatever the statistics say (a small bright object in a dark
    // scene lifts no percentile).
    const auto t1 = Clock::now();
    std::vector<Candidate> cands;
    find_markers(bgr, cands);
    find_edges(bgr, cands);
    ++marker_frames_;
    not_visible_.clear();
    for (size_t ci = 0; ci < classes_.size(); ++ci) {
        if (std::any_of(blobs.begin(), blobs.end(), [&](const Blob& b) { return b.ci == ci; })) continue;
        if (std::any_of(cands.begin(), cands.end(), [&](const Candidate& c) { return c.class_index == ci; })) continue;
        const std::string why = visibility(classes_[ci]);
        if (!why.empty()) not_visible_ += (not_visible_.empty() ? "" : "; ") + why;
    }
    for (const auto& b : blobs) {
        auto c = measure(b.ci, bgr, b.roi);
        if (!c) continue;
        // Coarse blobs that are parts of one object (print across it splits the 1/4-scale mask) grow into the
        // same outline: it is one object, measured once (from the largest part, which comes first).
        const bool seen = std::any_of(cands.begin(), cands.end(), [&](const Candidate& o) {
            return o.class_index == c->class_index &&
                   (o.bbox & c->bbox).area() > std::min(o.bbox.area(), c->bbox.area()) / 2;
        });
        if (!seen) cands.push_back(*c);
    }
    auto out = track(cands);
    if (timings) {
        timings->detect_ms = std::chrono::duration<double, std::milli>(t1 - t0).count();
        timings->measure_ms = ms_since(t1);
    }
    return out;
}

}  // namespace ranged
