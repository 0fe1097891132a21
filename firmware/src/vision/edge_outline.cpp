#include "vision/edge_outline.hpp"

#include <algorithm>
#include <array>
#include <climits>
#include <cmath>
#include <cstdint>
#include <optional>

#include <opencv2/imgproc.hpp>

namespace ranged {

namespace {

constexpr int kBorderPx = 3;
// The largest disc an opening is applied with at full resolution.
constexpr int kOpenDiscPx = 9;

// Per pixel, the largest L1 Sobel magnitude over the channels (a red box on grey-green has its edge in red).
// Sampled on every other row and column: a percentile needs no more.
cv::Mat colour_magnitude(const cv::Mat& dx, const cv::Mat& dy) {
    cv::Mat mag((dx.rows + 1) / 2, (dx.cols + 1) / 2, CV_16U);
    const int ch = dx.channels();
    for (int y = 0; y < mag.rows; ++y) {
        const auto* gx = dx.ptr<short>(2 * y);
        const auto* gy = dy.ptr<short>(2 * y);
        auto* m = mag.ptr<ushort>(y);
        for (int x = 0; x < mag.cols; ++x) {
            int best = 0;
            for (int k = 0; k < ch; ++k)
                best = std::max(best, std::abs(gx[2 * x * ch + k]) + std::abs(gy[2 * x * ch + k]));
            m[x] = static_cast<ushort>(std::min(best, 65535));
        }
    }
    return mag;
}

// The magnitude under which `fraction` of the pixels (inside the border) lie, from a histogram of 4-level bins.
double magnitude_percentile(const cv::Mat& mag, double fraction) {
    std::array<long, 1024> hist{};
    long total = 0;
    constexpr int b = (kBorderPx + 1) / 2;  // the border, on the sampled grid
    for (int y = b; y < mag.rows - b; ++y) {
        const auto* m = mag.ptr<ushort>(y);
        for (int x = b; x < mag.cols - b; ++x, ++total)
            ++hist[static_cast<size_t>(std::min(1023, m[x] / 4))];
    }
    const double want = fraction * static_cast<double>(total);
    long seen = 0;
    for (size_t k = 0; k < hist.size(); ++k) {
        seen += hist[k];
        if (static_cast<double>(seen) >= want) return 4.0 * static_cast<double>(k + 1);
    }
    return 4.0 * 1024;
}

// An object cut off by the image's edge has no edge along it: its outline is open there. Each set of edges that
// reaches the border band is closed along the band's inner row or column, from its first touch to its last, as
// if the image's edge were the object's.
void close_at_border(cv::Mat& edges) {
    const int b = kBorderPx;
    const int last_x = edges.cols - 1 - b, last_y = edges.rows - 1 - b;
    bool any = false;
    for (int x = b; x <= last_x && !any; ++x) any = edges.at<uchar>(b, x) || edges.at<uchar>(last_y, x);
    for (int y = b; y <= last_y && !any; ++y) any = edges.at<uchar>(y, b) || edges.at<uchar>(y, last_x);
    if (!any) return;
    cv::Mat labels;
    const int n = cv::connectedComponents(edges, labels, 8, CV_32S);
    // Per side, per set: the first and last touch along the side.
    std::vector<std::array<int, 2>> span(static_cast<size_t>(n));
    auto close_side = [&](bool row, int at, int from, int to) {
        for (auto& sp : span) sp = {INT32_MAX, -1};
        for (int i = from; i <= to; ++i) {
            const int l = row ? labels.at<int>(at, i) : labels.at<int>(i, at);
            if (l <= 0) continue;
            auto& sp = span[static_cast<size_t>(l)];
            sp[0] = std::min(sp[0], i), sp[1] = std::max(sp[1], i);
        }
        for (const auto& sp : span) {
            if (sp[1] <= sp[0]) continue;
            if (row) edges(cv::Range(at, at + 1), cv::Range(sp[0], sp[1] + 1)).setTo(255);
            else edges(cv::Range(sp[0], sp[1] + 1), cv::Range(at, at + 1)).setTo(255);
        }
    };
    close_side(true, b, b, last_x);
    close_side(true, last_y, b, last_x);
    close_side(false, b, b, last_y);
    close_side(false, last_x, b, last_y);
}

// The parts of a candidate's filled outline (`filled`, its bounding box's pixels, whose top left is `tl` in the
// image; `side` its turned rectangle's smaller side) left by an opening with a disc of `frac` of that side, largest
// first; nullopt when the disc is as large as the candidate. A large disc is applied at a reduced scale (its cost
// grows with its size), and the parts found there are cut back out of the full-resolution outline, so they keep
// its pixels.
std::optional<std::vector<std::vector<cv::Point>>> opened_parts(const cv::Mat& filled, cv::Point tl, double side,
                                                                double frac) {
    const int k = std::max(5, static_cast<int>(frac * side));
    if (k * 2 >= std::min(filled.cols, filled.rows)) return std::nullopt;
    const int f = std::max(1, k / kOpenDiscPx);
    cv::Mat small, opened;
    if (f > 1) {
        cv::resize(filled, small, cv::Size(std::max(1, filled.cols / f), std::max(1, filled.rows / f)), 0, 0,
                   cv::INTER_AREA);
        cv::threshold(small, small, 127, 255, cv::THRESH_BINARY);
    } else {
        small = filled;
    }
    const int ks = std::max(3, k / f) | 1;
    cv::morphologyEx(small, opened, cv::MORPH_OPEN, cv::getStructuringElement(cv::MORPH_ELLIPSE, {ks, ks}));
    if (f > 1) {
        cv::resize(opened, opened, filled.size(), 0, 0, cv::INTER_NEAREST);
        cv::dilate(opened, opened, cv::getStructuringElement(cv::MORPH_RECT, {2 * f + 1, 2 * f + 1}));
        opened &= filled;
    }
    std::vector<std::vector<cv::Point>> parts;
    cv::findContours(opened, parts, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE, tl);
    std::sort(parts.begin(), parts.end(), [](const auto& a, const auto& b) { return cv::contourArea(a) > cv::contourArea(b); });
    return parts;
}

}  // namespace

std::vector<std::vector<cv::Point>> edge_outlines(const cv::Mat& image, const EdgeOutlineParams& params,
                                                  const std::function<bool(const std::vector<cv::Point>&)>& fits) {
    std::vector<std::vector<cv::Point>> out;
    if (image.cols < 4 * kBorderPx || image.rows < 4 * kBorderPx) return out;
    cv::Mat dx, dy;
    cv::Sobel(image, dx, CV_16S, 1, 0, 3, 1, 0, cv::BORDER_REPLICATE);
    cv::Sobel(image, dy, CV_16S, 0, 1, 3, 1, 0, cv::BORDER_REPLICATE);
    // The strongest edges of this scene, whatever its light: the 99.9th percentile of the magnitude. Its median
    // is the noise's (most of a scene is flat): no threshold comes near it, or noise joins every outline.
    const cv::Mat mag = colour_magnitude(dx, dy);
    const double top = magnitude_percentile(mag, 0.999);
    const double noise = magnitude_percentile(mag, 0.5);
    const double floor_high = std::max(params.min_high, 3 * noise);

    auto inside_another = [&](const std::vector<cv::Point>& c) {
        const cv::Rect b = cv::boundingRect(c);
        const cv::Point2f mid(static_cast<float>(b.x) + static_cast<float>(b.width) / 2,
                              static_cast<float>(b.y) + static_cast<float>(b.height) / 2);
        return std::any_of(out.begin(), out.end(), [&](const auto& o) { return cv::pointPolygonTest(o, mid, false) >= 0; });
    };
    auto accept = [&](const std::vector<cv::Point>& c) {
        const double a = cv::contourArea(c);
        if (a < params.min_area_px || a > params.max_area_px || inside_another(c) || !fits(c)) return false;
        out.push_back(c);
        return true;
    };
    auto enough = [&] { return out.size() >= params.max_outlines; };
    // From the strongest edges down to the noise floor: an object with a strong outline is closed, and alone,
    // at a high threshold; a weaker one at a lower threshold, where texture may touch it (the opening below).
    double last_high = 0;
    for (double level : {0.5, 0.3, 0.18}) {
        if (enough()) break;
        const double high = std::max(floor_high, level * top);
        if (last_high > 0 && high >= last_high) break;  // at the floor already: no lower level to try
        last_high = high;
        cv::Mat edges;
        cv::Canny(dx, dy, edges, std::max(high / 2, 2 * noise), high);
        edges.rowRange(0, kBorderPx).setTo(0);
        edges.rowRange(edges.rows - kBorderPx, edges.rows).setTo(0);
        edges.colRange(0, kBorderPx).setTo(0);
        edges.colRange(edges.cols - kBorderPx, edges.cols).setTo(0);
        // A 3x3 dilation closes the one-pixel gaps Canny leaves at corners and junctions.
        cv::dilate(edges, edges, cv::getStructuringElement(cv::MORPH_RECT, {3, 3}));
        close_at_border(edges);
        std::vector<std::vector<cv::Point>> comps;
        cv::findContours(edges, comps, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
        std::vector<std::pair<double, size_t>> order;
        for (size_t i = 0; i < comps.size(); ++i) {
            const double a = cv::contourArea(comps[i]);
            if (a >= params.min_area_px) order.emplace_back(a, i);
        }
        std::sort(order.begin(), order.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
        if (order.size() > params.max_components) order.resize(params.max_components);
        for (const auto& [area, i] : order) {
            if (enough()) break;
            if (inside_another(comps[i])) continue;
            if (accept(comps[i])) continue;
            // Opened by ever larger discs until a part fits.
            const cv::RotatedRect rr = cv::minAreaRect(comps[i]);
            const cv::Rect box = cv::boundingRect(comps[i]);
            cv::Mat filled = cv::Mat::zeros(box.size(), CV_8U);
            cv::drawContours(filled, comps, static_cast<int>(i), cv::Scalar(255), cv::FILLED, cv::LINE_8,
                             cv::noArray(), 0, -box.tl());
            for (double frac : {0.05, 0.10, 0.20}) {
                const auto parts = opened_parts(filled, box.tl(), std::min(rr.size.width, rr.size.height), frac);
                if (!parts) break;  // the disc would take the whole candidate
                const auto fitting = std::find_if(parts->begin(), parts->end(), [&](const auto& p) {
                    return cv::contourArea(p) >= params.min_area_px && accept(p);
                });
                if (fitting != parts->end()) break;
            }
        }
    }
    return out;
}

}  // namespace ranged
