// Stereo ranger (the second paper's SAD block matching, Z = f * B / d, made a sensor).
#include "vision/stereo_ranger.hpp"

#include <algorithm>
#include <chrono>
#include <climits>
#include <cmath>
#include <future>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "common/region.hpp"
#include "common/text.hpp"

namespace ranged {

namespace {
using Clock = std::chrono::steady_clock;
double ms(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double, std::milli>(b - a).count(); }
// True when a CV_16SC2 map's x grows along its rows and its y down its columns.
bool is_monotone(const cv::Mat& map_xy) {
    for (int y = 0; y < map_xy.rows; ++y)
        for (int x = 0; x < map_xy.cols; ++x) {
            const cv::Vec2s m = map_xy.at<cv::Vec2s>(y, x);
            if (x + 1 < map_xy.cols && map_xy.at<cv::Vec2s>(y, x + 1)[0] < m[0]) return false;
            if (y + 1 < map_xy.rows && map_xy.at<cv::Vec2s>(y + 1, x)[1] < m[1]) return false;
        }
    return true;
}

}  // namespace

std::optional<double> nearest_disparity(std::vector<float>& valid, int min_area) {
    if (static_cast<int>(valid.size()) < min_area || min_area < 1) return std::nullopt;
    // The min_area-th largest disparity: one noisy pixel (or a few) never trips the zone.
    std::nth_element(valid.begin(), valid.begin() + (min_area - 1), valid.end(), std::greater<float>());
    return valid[static_cast<size_t>(min_area - 1)];
}

cv::Ptr<cv::StereoMatcher> StereoRanger::make_matcher(const StereoConfig& c) {
    if (c.matcher == "sgbm") {
        const int cn = 1;
        auto m = cv::StereoSGBM::create(c.min_disparity, c.num_disparities, c.block_size, 8 * cn * c.block_size * c.block_size,
                                        32 * cn * c.block_size * c.block_size, 1, c.prefilter_cap, c.uniqueness_ratio,
                                        c.speckle_window_px, c.speckle_range, cv::StereoSGBM::MODE_SGBM);
        return m;
    }
    auto m = cv::StereoBM::create(c.num_disparities, c.block_size);
    m->setPreFilterType(c.prefilter_type == "normalized_response" ? cv::StereoBM::PREFILTER_NORMALIZED_RESPONSE
                                                                  : cv::StereoBM::PREFILTER_XSOBEL);
    m->setPreFilterSize(c.prefilter_size);
    m->setPreFilterCap(c.prefilter_cap);
    m->setMinDisparity(c.min_disparity);
    m->setUniquenessRatio(c.uniqueness_ratio);
    m->setTextureThreshold(c.texture_threshold);
    m->setSpeckleWindowSize(c.speckle_window_px);
    m->setSpeckleRange(c.speckle_range);
    m->setDisp12MaxDiff(1);
    return m;
}

StereoRanger::StereoRanger(const StereoConfig& config, StereoCalibration calibration, std::vector<ObjectClass> classes,
                           std::vector<ZoneConfig> zones)
    : config_(config),
      cal_(std::move(calibration)),
      classes_(classes),
      zones_(std::move(zones)),
      detector_(std::move(classes)),
      focal_px_(cal_.focal_px()),
      baseline_m_(std::abs(cal_.baseline_m())) {
    // Built once: remapping per frame is then a table lookup.
    // Fixed-point maps (CV_16SC2 + interpolation table) take remap's fast path. The half-resolution maps are
    // the same rectification for images of half the size: focal lengths and centres halved (about pixel
    // centres), read from the raw image averaged 2x2.
    auto halved = [](const cv::Mat& m) {
        cv::Mat h = m.clone();
        for (int r = 0; r < 2; ++r) {
            h.row(r) *= 0.5;
            h.at<double>(r, 2) = (m.at<double>(r, 2) + 0.5) / 2 - 0.5;
        }
        return h;
    };
    const cv::Size half(cal_.image_size.width / 2, cal_.image_size.height / 2);
    for (int eye = 0; eye < 2; ++eye) {
        const cv::Mat& M = eye ? cal_.M2 : cal_.M1;
        const cv::Mat& D = eye ? cal_.D2 : cal_.D1;
        const cv::Mat& R = eye ? cal_.R2 : cal_.R1;
        const cv::Mat& P = eye ? cal_.P2 : cal_.P1;
        cv::initUndistortRectifyMap(M, D, R, P, cal_.image_size, CV_16SC2, maps_[eye][0].xy, maps_[eye][0].table);
        cv::initUndistortRectifyMap(halved(M), D, R, halved(P), half, CV_16SC2, maps_[eye][1].xy, maps_[eye][1].table);
        // At start, not on the first frame: a full scan of each map is 2 to 8 M instructions.
        for (auto& m : maps_[eye]) m.monotone = is_monotone(m.xy);
        // Whole frames, of which each frame greys only the part its passes sample (see rectified()).
        grey_[eye][0] = cv::Mat::zeros(cal_.image_size, CV_8U);
        grey_[eye][1] = cv::Mat::zeros(half, CV_8U);
    }
    raw_mask_ = cv::Mat::zeros(cal_.image_size, CV_8U);
    matcher_ = make_matcher(config_);
    // Objects are found on the raw left image (remapping a whole colour frame costs more than finding them),
    // then carried into rectified coordinates box by box. The detector gets no calibration: depth comes
    // from disparity, so its sub-pixel size measurement would be wasted work.
    const cv::Rect image(0, 0, cal_.image_size.width, cal_.image_size.height);
    for (size_t k = 0; k < zones_.size(); ++k) {
        const auto& z = zones_[k];
        if (z.source != ZoneSource::Stereo) continue;
        ZonePlan p;
        p.zone = k;
        p.rect = region_box(z.region_px, image);
        plan_zone(p);
        plans_.push_back(p);
    }
}

namespace {
int round_up_16(int n) { return (n + 15) / 16 * 16; }
}  // namespace

namespace {
// The coarse pass's block: half the configured one (odd), at least BM's smallest.
int half_block(const StereoConfig& c) { return std::max((c.block_size / 2) | 1, c.matcher == "bm" ? 5 : 1); }
// The half-resolution window from full-resolution disparity lo to the configured near end, rounded up to OpenCV's
// multiple of 16 on the far side where it can be, else on the near side.
SearchWindow half_window(const StereoConfig& c, int lo) {
    const int lo_c = lo / 2, hi_c = (c.min_disparity + c.num_disparities + 1) / 2, num_c = round_up_16(hi_c - lo_c);
    return {2, std::max(0, std::min(lo_c, hi_c - num_c)), num_c, half_block(c)};
}
}  // namespace

SearchWindow StereoRanger::full_window() const {
    return {1, config_.min_disparity, config_.num_disparities, config_.block_size};
}

void StereoRanger::plan_zone(ZonePlan& p) const {
    const auto& z = zones_[p.zone];
    const double fb = focal_px_ * baseline_m_;
    const int hi = config_.min_disparity + config_.num_disparities;
    const double release_m = z.distance_m + z.hysteresis_m;
    // A quarter pixel of disparity at half resolution is half a pixel at full: Z^2 / (f B) x 0.5 in depth.
    p.half_error_m = release_m * release_m / fb * 0.5;
    p.refine = config_.search == "needed" && p.half_error_m <= z.hysteresis_m / 2;
    if (!p.refine) {
        p.coarse = full_window();
        return;
    }
    // Coarse: the whole configured range at half resolution. It is what tells a far textured surface from a
    // near one (its uniqueness test sees every candidate, so a surface beyond a narrow window cannot alias
    // into it) and a blank surface from a far one (low_valid_disparity).
    p.coarse = half_window(config_, config_.min_disparity);
    // Fine: the disparities between the trip and the release distance, widened by four times the coarse
    // pass's error each way, at full resolution, searched only when the coarse depth falls in that band.
    const double margin_m = 4 * p.half_error_m;
    p.refine_near_m = std::max(z.distance_m - margin_m, min_range_m());
    p.refine_far_m = release_m + margin_m;
    const int d_top = static_cast<int>(std::ceil(fb / p.refine_near_m)) + 2;
    const int d_bot = std::max(config_.min_disparity, static_cast<int>(std::floor(fb / p.refine_far_m)) - 2);
    const int num = std::min(round_up_16(std::max(16, d_top - d_bot)), config_.num_disparities);
    p.fine = {1, std::max(config_.min_disparity, std::min(d_bot, hi - num)), num, config_.block_size};
}

void StereoRanger::set_zone_thresholds(size_t zone, double distance_m, double hysteresis_m) {
    if (zone >= zones_.size()) return;
    zones_[zone].distance_m = distance_m;
    zones_[zone].hysteresis_m = hysteresis_m;
    for (auto& p : plans_)
        if (p.zone == zone) plan_zone(p);
}

std::vector<std::string> StereoRanger::describe_plan() const {
    auto metres = [&](int d) { return d > 0 ? fixed(depth_m(d), 2) + " m" : std::string("infinity"); };
    auto window = [&](const SearchWindow& w) {
        return "disparities " + std::to_string(w.lo_px()) + "-" + std::to_string(w.hi_px()) + " (" +
               metres(w.hi_px()) + " to " + metres(w.lo_px()) + ")";
    };
    std::vector<std::string> out;
    for (const auto& p : plans_) {
        const auto& z = zones_[p.zone];
        std::string s = "stereo: zone " + z.name + " (" + std::to_string(p.rect.width) + "x" +
                        std::to_string(p.rect.height) + " px at " + std::to_string(p.rect.x) + "," +
                        std::to_string(p.rect.y) + "): ";
        if (p.refine)
            s += "half resolution, " + window(p.coarse) + ", block " + std::to_string(p.coarse.block_size) +
                 "; a depth within " + fixed(p.refine_near_m, 2) + "-" + fixed(p.refine_far_m, 2) +
                 " m is matched again at full resolution, " + window(p.fine);
        else
            s += "full resolution, " + window(p.coarse) +
                 (config_.search == "full" ? " (search = \"full\")"
                                           : " (half resolution's depth error " + fixed(p.half_error_m, 3) +
                                                 " m is over half the hysteresis)");
        out.push_back(s);
    }
    for (const auto& c : classes_) {
        std::string s = "stereo: object " + c.name + ": ";
        if (config_.search == "full") {
            s += "full resolution, " + window(full_window()) + " on its box";
        } else {
            s += "half resolution on its box, then full resolution over 16 disparities around its own";
            if (c.max_distance_m) s += "; nearer than " + fixed(*c.max_distance_m, 2) + " m (max_distance_m)";
        }
        out.push_back(s);
    }
    return out;
}

cv::Rect StereoRanger::to_rectified(const cv::Rect& raw) const {
    // Corners and edge midpoints: lens distortion bends the edges, so the corners alone can miss a bulge.
    std::vector<cv::Point2f> pts, moved;
    for (int i = 0; i <= 2; ++i)
        for (int j = 0; j <= 2; ++j)
            if (i != 1 || j != 1)
                pts.emplace_back(static_cast<float>(raw.x) + static_cast<float>(raw.width * i) / 2.0f,
                                 static_cast<float>(raw.y) + static_cast<float>(raw.height * j) / 2.0f);
    cv::undistortPoints(pts, moved, cal_.M1, cal_.D1, cal_.R1, cal_.P1);
    const cv::Rect r = cv::boundingRect(moved);
    return cv::Rect(r.x - 1, r.y - 1, r.width + 2, r.height + 2) &
           cv::Rect(0, 0, cal_.image_size.width, cal_.image_size.height);
}

cv::Rect StereoRanger::sampled_rect(const Maps& maps, const cv::Rect& crop, cv::Size raw) {
    const cv::Mat& map_xy = maps.xy;
    // A CV_16SC2 map holds each output pixel's integer source pixel; bilinear interpolation also reads the
    // pixel right of and below it. Where the map's x grows along rows and its y down columns (checked at start:
    // a lens model that folds near the corners fails it), a crop's extremes lie on its border, and the
    // border's source pixels bound what it samples; otherwise every pixel is scanned.
    int x0 = INT_MAX, y0 = INT_MAX, x1 = INT_MIN, y1 = INT_MIN;
    auto at = [&](int x, int y) {
        const cv::Vec2s m = map_xy.at<cv::Vec2s>(y, x);
        x0 = std::min<int>(x0, m[0]);
        x1 = std::max<int>(x1, m[0]);
        y0 = std::min<int>(y0, m[1]);
        y1 = std::max<int>(y1, m[1]);
    };
    const int r = crop.x + crop.width - 1, b = crop.y + crop.height - 1;
    if (maps.monotone) {
        for (int x = crop.x; x <= r; ++x) at(x, crop.y), at(x, b);
        for (int y = crop.y; y <= b; ++y) at(crop.x, y), at(r, y);
    } else {
        for (int y = crop.y; y <= b; ++y)
            for (int x = crop.x; x <= r; ++x) at(x, y);
    }
    if (x0 > x1) return {};
    return cv::Rect(cv::Point(x0, y0), cv::Point(x1 + 2, y1 + 2)) & cv::Rect(cv::Point(), raw);
}

cv::Mat StereoRanger::rectified(const cv::Mat& raw_bgr, int eye, int scale, const cv::Rect& crop) {
    const Maps& m = maps_[eye][scale - 1];
    cv::Mat& grey = grey_[eye][scale - 1];
    const cv::Rect need = sampled_rect(m, crop, grey.size());
    auto filled = [&](int sc, const cv::Rect& r) {
        for (const auto& g : greyed_[eye][sc - 1])
            if ((g & r) == r) return true;
        greyed_[eye][sc - 1].push_back(r);
        return false;
    };
    if (!need.empty() && !filled(scale, need)) {
        const cv::Rect full = scale == 1 ? need : cv::Rect(need.tl() * 2, need.size() * 2);
        if (scale == 1 || !filled(1, full)) cv::cvtColor(raw_bgr(full), grey_[eye][0](full), cv::COLOR_BGR2GRAY);
        // Area averaging: each half-resolution pixel is the mean of its four, so fine texture does not alias.
        if (scale == 2) cv::resize(grey_[eye][0](full), grey(need), need.size(), 0, 0, cv::INTER_AREA);
    }
    cv::Mat out;
    cv::remap(grey, out, m.xy(crop), m.table(crop), cv::INTER_LINEAR);
    return out;
}

double StereoRanger::min_range_m() const {
    return focal_px_ * baseline_m_ / std::max(1, config_.min_disparity + config_.num_disparities);
}

cv::Mat StereoRanger::match_full(const cv::Mat& l, const cv::Mat& r) const {
    cv::Mat d;
    matcher_->compute(l, r, d);
    return d;
}

cv::Ptr<cv::StereoMatcher> StereoRanger::matcher_for(int band, const SearchWindow& w) {
    auto& m = band_matchers_[{band, w.block_size, w.scale}];
    if (!m) {
        StereoConfig c = config_;
        c.block_size = w.block_size;
        // A half-resolution pixel is four: the texture sum and the speckle area shrink with the block's area.
        const double area = static_cast<double>(w.block_size * w.block_size) / (config_.block_size * config_.block_size);
        c.texture_threshold = static_cast<int>(std::lround(config_.texture_threshold * area));
        c.speckle_window_px = config_.speckle_window_px / (w.scale * w.scale);
        m = make_matcher(c);
    }
    m->setMinDisparity(w.min_disparity);
    m->setNumDisparities(w.num_disparities);
    return m;
}

cv::Mat StereoRanger::match(const cv::Mat& left_bgr, const cv::Mat& right_bgr, const cv::Rect& rect,
                            const SearchWindow& w, cv::Point& origin, long& work) {
    const int sc = w.scale;
    const cv::Rect image(cv::Point(), grey_[0][sc - 1].size());
    const int x0 = rect.x / sc, y0 = rect.y / sc;
    const int x1 = (rect.x + rect.width + sc - 1) / sc, y1 = (rect.y + rect.height + sc - 1) / sc;
    // Matching a pixel needs the num pixels left of it and half a block (or pre-filter window) around.
    // An output pixel depends on half a block around it, each of whose pixels on half a pre-filter window.
    const int margin = w.block_size / 2 + config_.prefilter_size / 2 + 1;
    cv::Rect left(x0 - w.num_disparities - margin, y0 - margin, x1 - x0 + w.num_disparities + 2 * margin,
                  y1 - y0 + 2 * margin);
    left &= image;
    // The right view shifted by the window's minimum: it must lie inside the image too.
    const int shift = w.min_disparity;
    if (left.x < shift) {
        left.width -= shift - left.x;
        left.x = shift;
    }
    origin = left.tl() * sc;
    // OpenCV's matchers refuse a block as large as the image, and a view no wider than the search.
    if (left.width <= std::max(w.num_disparities, w.block_size) || left.height <= w.block_size) return {};
    const auto t0 = Clock::now();
    const cv::Mat l = rectified(left_bgr, 0, sc, left), r = rectified(right_bgr, 1, sc, left - cv::Point(shift, 0));
    const auto t1 = Clock::now();
    work += static_cast<long>(l.cols) * l.rows * w.num_disparities;
    SearchWindow searched = w;
    searched.min_disparity = 0;
    cv::Mat disp(l.size(), CV_16S);
    // SGBM's paths run across rows: bands would change its result, so it runs in one piece.
    const int bands = config_.matcher == "sgbm" ? 1 : std::max(1, std::min(config_.threads, l.rows / 32));
    if (bands == 1) {
        matcher_for(0, searched)->compute(l, r, disp);
    } else {
        // Bands of rows, each with its own matcher (a matcher keeps its buffers), overlapping by the block and
        // the pre-filter so that every row is matched as in one piece; the frame loop waits for all of them.
        const int overlap = w.block_size / 2 + config_.prefilter_size / 2 + 2;
        std::vector<cv::Ptr<cv::StereoMatcher>> matchers(static_cast<size_t>(bands));
        for (int b = 0; b < bands; ++b) matchers[static_cast<size_t>(b)] = matcher_for(b, searched);  // made here, on this thread
        auto run = [&](int b) {
            const int a0r = l.rows * b / bands, a1r = l.rows * (b + 1) / bands;
            const int a0 = std::max(0, a0r - overlap), a1 = std::min(l.rows, a1r + overlap);
            cv::Mat part;
            matchers[static_cast<size_t>(b)]->compute(l.rowRange(a0, a1), r.rowRange(a0, a1), part);
            part.rowRange(a0r - a0, a1r - a0).copyTo(disp.rowRange(a0r, a1r));
        };
        std::vector<std::future<void>> jobs;
        for (int b = 1; b < bands; ++b) jobs.push_back(std::async(std::launch::async, run, b));
        run(0);
        for (auto& j : jobs) j.get();
    }
    rectify_ms_ += ms(t0, t1);
    match_ms_ += ms(t1, Clock::now());
    return disp;
}

StereoResult StereoRanger::process(const cv::Mat& left_bgr, const cv::Mat& right_bgr) {
    StereoResult out;
    out.zone_depth_m.assign(zones_.size(), std::nullopt);
    rectify_ms_ = match_ms_ = 0;
    for (auto& eye : greyed_)
        for (auto& g : eye) g.clear();
    const auto t0 = Clock::now();
    const cv::Rect image(cv::Point(), cal_.image_size);
    // Objects are found on the raw left image and their boxes carried into rectified coordinates: no
    // whole colour frame is remapped. The matcher needs only grey, and only in the regions it matches.
    std::vector<ObjectReport> found;
    std::vector<cv::Rect> rect_boxes;  // rect_boxes[i]: found[i].bbox (raw, as reported) rectified
    if (!classes_.empty()) {
        found = detector_.process(left_bgr);
        out.not_visible = detector_.not_visible();
        for (const auto& o : found) rect_boxes.push_back(to_rectified(o.bbox));
    }
    const auto t1 = Clock::now();
    auto pass = [&](const cv::Rect& r, const SearchWindow& w, cv::Point& origin) {
        return match(left_bgr, right_bgr, r, w, origin, out.pixel_disparities);
    };
    // A matched value in full-resolution pixels, or a negative one where there is none: the matcher searched
    // [0, num) of the shifted view and marks a pixel without a match (too little texture, not unique) -16; a
    // value at 0, the window's far edge, is a surface at or beyond it; the first num columns have no reach.
    auto value = [](const cv::Mat& d, const SearchWindow& w, int x, int y) -> float {
        if (x < w.num_disparities || y < 0 || x >= d.cols || y >= d.rows) return -1;  // an empty map has 0 cols
        const int16_t v = d.at<int16_t>(y, x);
        if (v <= 0) return -1;
        return (static_cast<float>(v) / 16.0f + static_cast<float>(w.min_disparity)) * static_cast<float>(w.scale);
    };

    // Zones: the nearest obstacle of any colour in the region.
    struct Coarse {
        cv::Mat disp;
        cv::Point origin;
        const ZonePlan* plan;
    };
    std::vector<Coarse> coarse;
    for (const auto& p : plans_) {
        const auto& z = zones_[p.zone];
        Coarse c{cv::Mat(), {}, &p};
        c.disp = pass(p.rect, p.coarse, c.origin);
        coarse.push_back(c);
        if (c.disp.empty()) continue;
        const int s = p.coarse.scale;
        cv::Mat mask = cv::Mat::zeros(c.disp.size(), CV_8U);
        if (z.region_px.empty()) {
            mask.setTo(255);
        } else {
            std::vector<cv::Point> pts;
            for (const auto& q : z.region_px)
                pts.emplace_back((static_cast<int>(q.x) - c.origin.x) / s, (static_cast<int>(q.y) - c.origin.y) / s);
            cv::fillPoly(mask, std::vector<std::vector<cv::Point>>{pts}, 255);
        }
        // Columns left of the matcher's reach have no disparity: not part of any region's verdict.
        mask.colRange(0, std::min(mask.cols, p.coarse.num_disparities)).setTo(0);
        std::vector<float> vals;
        long pixels = 0;
        for (int y = 0; y < mask.rows; ++y) {
            const uchar* m = mask.ptr<uchar>(y);
            for (int x = 0; x < mask.cols; ++x) {
                if (!m[x]) continue;
                ++pixels;
                if (const float v = value(c.disp, p.coarse, x, y); v > 0) vals.push_back(v);
            }
        }
        // A blank surface gives no matches: nearly no valid pixels is a fault, not "nothing there".
        if (pixels > 0 && static_cast<double>(vals.size()) < 0.05 * static_cast<double>(pixels))
            out.low_valid_disparity = true;
        const int min_area = (z.min_area_px + s * s - 1) / (s * s);
        std::optional<double> depth;
        if (auto d = nearest_disparity(vals, min_area); d && *d > 0) depth = depth_m(*d);
        if (p.refine && depth && *depth >= p.refine_near_m && *depth <= p.refine_far_m) {
            // Near a threshold: the same region at full resolution over the band's disparities. A pixel the
            // coarse pass puts nearer than the band keeps its coarse value (the fine window cannot see it).
            ++out.refined_zones;
            cv::Point fo;
            const cv::Mat fd = pass(p.rect, p.fine, fo);
            std::vector<float> fine_vals;
            const auto top = static_cast<float>(p.fine.hi_px() - 1), bottom = static_cast<float>(p.fine.lo_px() + 1);
            for (int y = 0; y < mask.rows; ++y) {
                const uchar* m = mask.ptr<uchar>(y);
                for (int x = 0; x < mask.cols; ++x) {
                    if (!m[x]) continue;
                    const float cd = value(c.disp, p.coarse, x, y);
                    for (int j = 0; j < s; ++j)
                        for (int i = 0; i < s; ++i) {
                            // Nearer than the band: the fine window cannot see it, the coarse value stands.
                            if (cd >= top) {
                                fine_vals.push_back(cd);
                                continue;
                            }
                            // Elsewhere the fine value refines a coarse match it agrees with (the coarse error
                            // is a half-resolution pixel or two); where they disagree, or the fine pass finds
                            // nothing, the coarse value stands: the narrow window has no view of the candidates
                            // outside it, so it may not move a pixel on its own. Where the coarse pass found no
                            // match, the fine pass's own (unique within its window) is taken.
                            const float f = value(fd, p.fine, c.origin.x + s * x + i - fo.x, c.origin.y + s * y + j - fo.y);
                            const bool f_ok = f > bottom && f < top;
                            if (cd > 0) fine_vals.push_back(f_ok && std::abs(f - cd) <= 2.0f * static_cast<float>(s) ? f : cd);
                            else if (f_ok) fine_vals.push_back(f);
                        }
                }
            }
            if (auto d = nearest_disparity(fine_vals, z.min_area_px); d && *d > 0) depth = depth_m(*d);
        }
        out.zone_depth_m[p.zone] = depth;
    }

    // Objects: a robust statistic (median) of the valid disparities inside the object's colour mask, from the
    // half-resolution pass (a zone's, where its region holds the box), then at full resolution over 16
    // disparities around it.
    const int hi = config_.min_disparity + config_.num_disparities;
    for (size_t i = 0; i < found.size(); ++i) {
        auto& o = found[i];
        o.distance_m.reset();  // until matched pixels on it say otherwise (its size-based value is not used)
        const cv::Rect box = rect_boxes[i] & image;
        if (box.area() == 0) continue;
        const auto it = std::find_if(classes_.begin(), classes_.end(),
                                     [&](const ObjectClass& c) { return c.name == o.class_name; });
        // The class's mask on the raw image, carried into the rectified box by the map (nearest pixel).
        const cv::Rect raw = cv::Rect(o.bbox.x - 2, o.bbox.y - 2, o.bbox.width + 4, o.bbox.height + 4) & image;
        cv::Mat hsv, raw_m, mask;
        if (it->method == DetectMethod::Hsv) cv::cvtColor(left_bgr(raw), hsv, cv::COLOR_BGR2HSV);
        detector_.class_mask(*it, left_bgr(raw), hsv, raw_m);
        raw_m.copyTo(raw_mask_(raw));
        cv::remap(raw_mask_, mask, maps_[0][0].xy(box), cv::noArray(), cv::INTER_NEAREST);
        raw_mask_(raw).setTo(0);
        auto median_in = [&](const cv::Mat& d, const SearchWindow& w, const cv::Point& origin, float lo,
                             float hi_px) -> std::optional<double> {
            std::vector<float> vals;
            for (int y = 0; y < mask.rows; ++y) {
                const uchar* m = mask.ptr<uchar>(y);
                for (int x = 0; x < mask.cols; ++x) {
                    if (!m[x]) continue;
                    const int ax = box.x + x - origin.x, ay = box.y + y - origin.y;
                    const float v = value(d, w, ax / w.scale, ay / w.scale);
                    if (v > lo && v < hi_px) vals.push_back(v);
                }
            }
            if (vals.size() < 20) return std::nullopt;  // too few matched pixels on it: not ranged
            std::nth_element(vals.begin(), vals.begin() + static_cast<long>(vals.size() / 2), vals.end());
            return vals[vals.size() / 2];
        };
        if (config_.search == "full") {
            cv::Point origin;
            const SearchWindow w = full_window();
            const cv::Mat d = pass(box, w, origin);
            if (auto m = median_in(d, w, origin, 0, 1e9f)) o.distance_m = depth_m(*m);
            continue;
        }
        // Coarse: a zone's map where its region holds the box, else the box's own at half resolution, from
        // the class's max_distance_m (or the configured far end) to the configured near end.
        // The class's farthest distance as a disparity, kept inside the window (a max_distance_m nearer than the
        // minimum range is refused at start; this only keeps a window of at least 32 disparities).
        const double far_px = it->max_distance_m ? focal_px_ * baseline_m_ / *it->max_distance_m : 0.0;
        const int far_d = std::clamp(static_cast<int>(std::floor(std::min(far_px, static_cast<double>(hi)))) - 2,
                                     config_.min_disparity, std::max(config_.min_disparity, hi - 32));
        cv::Mat cd;
        cv::Point co;
        SearchWindow cw;
        for (const auto& c : coarse)
            if (!c.disp.empty() && c.plan->coarse.scale == 2 && (box & c.plan->rect) == box) {
                cd = c.disp, co = c.origin, cw = c.plan->coarse;
                break;
            }
        if (cd.empty()) {
            cw = half_window(config_, far_d);
            cd = pass(box, cw, co);
        }
        const auto dc = median_in(cd, cw, co, static_cast<float>(far_d), 1e9f);
        if (!dc || *dc <= far_px) continue;  // unmatched, or at or beyond the class's farthest distance
        const int d0 = static_cast<int>(std::floor(*dc)) - 8;
        const SearchWindow fw{1, std::max(config_.min_disparity, std::min(d0, hi - 16)), 16, config_.block_size};
        cv::Point fo;
        const cv::Mat fd = pass(box, fw, fo);
        // A value at either edge of the narrow window is clamped there, not measured.
        const auto dm = median_in(fd, fw, fo, static_cast<float>(fw.lo_px() + 1), static_cast<float>(fw.hi_px() - 1));
        o.distance_m = depth_m(dm ? *dm : *dc);
    }
    std::sort(found.begin(), found.end(), [](const ObjectReport& a, const ObjectReport& b) {
        return a.distance_m.value_or(1e9) < b.distance_m.value_or(1e9);
    });
    out.objects = found;
    const auto t2 = Clock::now();
    out.detect_ms = ms(t0, t1);
    out.rectify_ms = rectify_ms_;
    out.match_ms = match_ms_;
    out.measure_ms = ms(t1, t2) - rectify_ms_ - match_ms_;
    return out;
}

}  // namespace ranged
