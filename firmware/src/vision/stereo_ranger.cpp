// Stereo ranger (the second paper's SAD block matching, Z = f * B / d, made a sensor).
#include "vision/stereo_ranger.hpp"

#include <algorithm>
#include <chrono>
#include <climits>
#include <cmath>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

namespace ranged {

namespace {
using Clock = std::chrono::steady_clock;
double ms(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double, std::milli>(b - a).count(); }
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
    // Fixed-point maps (CV_16SC2 + interpolation table) take remap's fast path.
    cv::initUndistortRectifyMap(cal_.M1, cal_.D1, cal_.R1, cal_.P1, cal_.image_size, CV_16SC2, map1x_, map1y_);
    cv::initUndistortRectifyMap(cal_.M2, cal_.D2, cal_.R2, cal_.P2, cal_.image_size, CV_16SC2, map2x_, map2y_);
    matcher_ = make_matcher(config_);
    // Whole frames, of which each frame greys only the part the band samples (see process()).
    left_grey_ = cv::Mat::zeros(cal_.image_size, CV_8U);
    right_grey_ = cv::Mat::zeros(cal_.image_size, CV_8U);
    // Objects are found on the raw left image (remapping a whole colour frame costs more than finding them),
    // then carried into rectified coordinates box by box. The detector gets no calibration: depth comes
    // from disparity, so its sub-pixel size measurement would be wasted work.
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

cv::Rect StereoRanger::sampled_rect(const cv::Mat& map_xy, const cv::Rect& crop) const {
    // A CV_16SC2 map holds each output pixel's integer source pixel; bilinear interpolation also reads the
    // pixel right of and below it.
    int x0 = INT_MAX, y0 = INT_MAX, x1 = INT_MIN, y1 = INT_MIN;
    for (int y = crop.y; y < crop.y + crop.height; ++y) {
        const cv::Vec2s* m = map_xy.ptr<cv::Vec2s>(y) + crop.x;
        for (int x = 0; x < crop.width; ++x) {
            x0 = std::min<int>(x0, m[x][0]);
            x1 = std::max<int>(x1, m[x][0]);
            y0 = std::min<int>(y0, m[x][1]);
            y1 = std::max<int>(y1, m[x][1]);
        }
    }
    if (x0 > x1) return {};
    return cv::Rect(cv::Point(x0, y0), cv::Point(x1 + 2, y1 + 2)) &
           cv::Rect(0, 0, cal_.image_size.width, cal_.image_size.height);
}

double StereoRanger::min_range_m() const {
    return focal_px_ * baseline_m_ / std::max(1, config_.min_disparity + config_.num_disparities);
}

cv::Mat StereoRanger::match_full(const cv::Mat& l, const cv::Mat& r) const {
    cv::Mat d;
    matcher_->compute(l, r, d);
    return d;
}

StereoResult StereoRanger::process(const cv::Mat& left_bgr, const cv::Mat& right_bgr) {
    StereoResult out;
    out.zone_depth_m.assign(zones_.size(), std::nullopt);
    const auto t0 = Clock::now();
    const cv::Size size = cal_.image_size;
    // Objects are found on the raw left image and their boxes carried into rectified coordinates: no
    // whole colour frame is remapped. The matcher needs only grey, and only in the band.
    std::vector<ObjectReport> found;
    std::vector<cv::Rect> rect_boxes;  // rect_boxes[i]: found[i].bbox (raw, as reported) rectified
    if (!classes_.empty()) {
        found = detector_.process(left_bgr);
        out.not_visible = detector_.not_visible();
        for (const auto& o : found) rect_boxes.push_back(to_rectified(o.bbox));
    }
    // The band: the union of the stereo zones' regions and the objects' boxes.
    cv::Rect band;
    for (const auto& z : zones_) {
        if (z.source != ZoneSource::Stereo) continue;
        cv::Rect r(0, 0, size.width, size.height);
        if (!z.region_px.empty()) {
            std::vector<cv::Point> pts;
            for (const auto& p : z.region_px) pts.emplace_back(static_cast<int>(p.x), static_cast<int>(p.y));
            r = cv::boundingRect(pts);
        }
        band = band.area() ? (band | r) : r;
    }
    for (const auto& b : rect_boxes) band = band.area() ? (band | b) : b;
    band &= cv::Rect(0, 0, size.width, size.height);
    if (band.area() == 0) {
        out.objects = found;
        return out;
    }
    // Matching a pixel at x needs the right image from x - (min + num) disparities and half a block around.
    const int half = config_.block_size / 2 + 1;
    const int reach = config_.min_disparity + config_.num_disparities;
    cv::Rect crop(band.x - reach - half, band.y - half, band.width + reach + 2 * half, band.height + 2 * half);
    crop &= cv::Rect(0, 0, size.width, size.height);
    // Grey only the raw pixels that the crop's maps sample, then remap one channel: cheaper than remapping
    // three channels, and than greying the whole frame when the band is small.
    if (crop != sampled_for_) {
        sampled_for_ = crop;
        left_sampled_ = sampled_rect(map1x_, crop);
        right_sampled_ = sampled_rect(map2x_, crop);
    }
    cv::Mat lg = left_grey_(left_sampled_), rg = right_grey_(right_sampled_), lr, rr;
    if (!lg.empty()) cv::cvtColor(left_bgr(left_sampled_), lg, cv::COLOR_BGR2GRAY);
    if (!rg.empty()) cv::cvtColor(right_bgr(right_sampled_), rg, cv::COLOR_BGR2GRAY);
    cv::remap(left_grey_, lr, map1x_(crop), map1y_(crop), cv::INTER_LINEAR);
    cv::remap(right_grey_, rr, map2x_(crop), map2y_(crop), cv::INTER_LINEAR);
    const auto t1 = Clock::now();
    cv::Mat disp16;
    matcher_->compute(lr, rr, disp16);
    const auto t2 = Clock::now();
    out.band = crop;
    const int16_t invalid_below = static_cast<int16_t>(config_.min_disparity * 16);
    auto valid_in = [&](const cv::Mat& mask_crop, std::vector<float>& vals, long& pixels) {
        pixels = 0;
        for (int y = 0; y < disp16.rows; ++y) {
            const int16_t* d = disp16.ptr<int16_t>(y);
            const uchar* m = mask_crop.ptr<uchar>(y);
            for (int x = 0; x < disp16.cols; ++x) {
                if (!m[x]) continue;
                ++pixels;
                if (d[x] > invalid_below) vals.push_back(d[x] / 16.0f);
            }
        }
    };
    // Objects: a robust statistic (median) of the valid disparities inside the object's colour mask.
    for (size_t i = 0; i < found.size(); ++i) {
        auto& o = found[i];
        cv::Mat mask = cv::Mat::zeros(crop.size(), CV_8U);
        const cv::Rect box = (rect_boxes[i] & crop) - crop.tl();
        if (box.area() > 0) {
            cv::Mat hsv, m, patch;
            const cv::Rect at = box + crop.tl();
            cv::remap(left_bgr, patch, map1x_(at), map1y_(at), cv::INTER_LINEAR);
            cv::cvtColor(patch, hsv, cv::COLOR_BGR2HSV);
            const auto it = std::find_if(classes_.begin(), classes_.end(),
                                         [&](const ObjectClass& c) { return c.name == o.class_name; });
            detector_.class_mask(*it, patch, hsv, m);
            m.copyTo(mask(box));
        }
        std::vector<float> vals;
        long pixels = 0;
        valid_in(mask, vals, pixels);
        if (vals.size() >= 20) {
            std::nth_element(vals.begin(), vals.begin() + static_cast<long>(vals.size() / 2), vals.end());
            const double d = vals[vals.size() / 2];
            o.distance_m = d > 0 ? std::optional<double>(depth_m(d)) : std::nullopt;
        } else {
            o.distance_m.reset();  // too few matched pixels on it: not ranged (its size-based value is not used)
        }
    }
    std::sort(found.begin(), found.end(), [](const ObjectReport& a, const ObjectReport& b) {
        return a.distance_m.value_or(1e9) < b.distance_m.value_or(1e9);
    });
    out.objects = found;
    // Zones: the nearest obstacle of any colour in the region.
    for (size_t k = 0; k < zones_.size(); ++k) {
        const auto& z = zones_[k];
        if (z.source != ZoneSource::Stereo) continue;
        cv::Mat mask = cv::Mat::zeros(crop.size(), CV_8U);
        if (z.region_px.empty()) {
            mask.setTo(255);
        } else {
            std::vector<cv::Point> pts;
            for (const auto& p : z.region_px)
                pts.emplace_back(static_cast<int>(p.x) - crop.x, static_cast<int>(p.y) - crop.y);
            cv::fillPoly(mask, std::vector<std::vector<cv::Point>>{pts}, 255);
        }
        // Columns left of the matcher's reach have no disparity: not part of any region's verdict.
        const int dead = std::max(0, reach - crop.x);
        if (dead > 0) mask(cv::Rect(0, 0, std::min(dead, mask.cols), mask.rows)).setTo(0);
        std::vector<float> vals;
        long pixels = 0;
        valid_in(mask, vals, pixels);
        // A blank surface gives no matches: nearly no valid pixels is a fault, not "nothing there".
        if (pixels > 0 && static_cast<double>(vals.size()) < 0.05 * static_cast<double>(pixels))
            out.low_valid_disparity = true;
        if (auto d = nearest_disparity(vals, z.min_area_px); d && *d > 0) out.zone_depth_m[k] = depth_m(*d);
    }
    const auto t3 = Clock::now();
    out.rectify_ms = ms(t0, t1);
    out.match_ms = ms(t1, t2);
    out.measure_ms = ms(t2, t3);
    return out;
}

}  // namespace ranged
