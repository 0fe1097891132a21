// The daemon's stereo matcher on Middlebury's tsukuba and venus (../shared/data/middlebury, its SOURCES.md):
// floors on the bad-pixel rate, density and median error against ground truth, so a change to the matcher's
// defaults that loses quality fails here. make bench prints the same figures beside OpenCV's sample.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>

#include "vision/stereo_ranger.hpp"

namespace {

namespace fs = std::filesystem;

// Beside the repository, as the integration tests find it (the tests run from the repository's root).
fs::path middlebury() {
    const char* env = std::getenv("RANGED_SHARED_DATA");
    return fs::path(env ? env : "../shared/data") / "middlebury";
}

struct Scene {
    const char* left;
    const char* right;
    const char* truth;
    double truth_scale;  // ground truth grey level per pixel of disparity
    int border_px;      // tsukuba's ground truth is not valid near the edges
};

struct Scores {
    double bad2_pct;     // known pixels with no disparity or one more than 2 px off (Middlebury's convention)
    double density_pct;  // known pixels with a disparity
    double median_err_px;
};

Scores score(const cv::Mat& disp16, const cv::Mat& truth_grey, const Scene& s) {
    cv::Mat gt;
    truth_grey.convertTo(gt, CV_32F, 1.0 / s.truth_scale);
    long known = 0, bad = 0, valid = 0;
    std::vector<float> errs;
    for (int y = s.border_px; y < gt.rows - s.border_px; ++y)
        for (int x = s.border_px; x < gt.cols - s.border_px; ++x) {
            const float g = gt.at<float>(y, x);
            if (g <= 0) continue;
            ++known;
            const int16_t d = disp16.at<int16_t>(y, x);
            if (d <= 0) {
                ++bad;
                continue;
            }
            ++valid;
            const float e = std::abs(static_cast<float>(d) / 16.0f - g);
            errs.push_back(e);
            if (e > 2.0f) ++bad;
        }
    std::nth_element(errs.begin(), errs.begin() + static_cast<long>(errs.size() / 2), errs.end());
    return {100.0 * static_cast<double>(bad) / static_cast<double>(known),
            100.0 * static_cast<double>(valid) / static_cast<double>(known), errs.empty() ? 1e9 : static_cast<double>(errs[errs.size() / 2])};
}

struct Pair {
    cv::Mat left, right, truth;
    int num_disparities;
};

bool load(const Scene& s, Pair& p) {
    const fs::path d = middlebury();
    p.left = cv::imread((d / s.left).string(), cv::IMREAD_GRAYSCALE);
    p.right = cv::imread((d / s.right).string(), cv::IMREAD_GRAYSCALE);
    p.truth = cv::imread((d / s.truth).string(), cv::IMREAD_GRAYSCALE);
    p.num_disparities = ((p.left.cols / 8) + 15) & -16;  // OpenCV's stereo_match sample's rule
    return !p.left.empty() && !p.right.empty() && !p.truth.empty();
}

const Scene kTsukuba{"tsukuba/scene1.row3.col3.ppm", "tsukuba/scene1.row3.col4.ppm", "tsukuba/truedisp.row3.col3.pgm",
                     16.0, 18};
const Scene kVenus{"venus/im2.ppm", "venus/im6.ppm", "venus/disp2.pgm", 8.0, 0};

Scores daemon_matcher(const Pair& p, const Scene& s, const std::string& matcher) {
    ranged::StereoConfig c;  // the daemon's defaults, as a [stereo] table that sets only these keys
    c.matcher = matcher;
    c.num_disparities = p.num_disparities;
    cv::Mat d;
    ranged::StereoRanger::make_matcher(c)->compute(p.left, p.right, d);
    return score(d, p.truth, s);
}

// OpenCV's samples/cpp/stereo_match.cpp with its defaults for BM (9x9 block).
Scores opencv_sample_bm(const Pair& p, const Scene& s) {
    auto m = cv::StereoBM::create(p.num_disparities, 9);
    m->setPreFilterCap(31);
    m->setTextureThreshold(10);
    m->setUniquenessRatio(15);
    m->setSpeckleWindowSize(100);
    m->setSpeckleRange(32);
    m->setDisp12MaxDiff(1);
    cv::Mat d;
    m->compute(p.left, p.right, d);
    return score(d, p.truth, s);
}

#define LOAD_OR_SKIP(scene, pair)                                                                             \
    Pair pair;                                                                                                \
    if (!load(scene, pair))                                                                                   \
        GTEST_SKIP() << middlebury() << " not found: the shared data folder is expected beside the repository " \
                                        "(or set RANGED_SHARED_DATA)";

}  // namespace

// Measured when written (bad > 2 px / density / median error): tsukuba BM 22.7 / 80.8 / 0.19,
// venus BM 27.5 / 74.6 / 0.06; OpenCV's sample BM 25.5 / 76.9 and 30.1 / 71.4.
TEST(StereoMiddlebury, BlockMatcherBeatsOpenCVsSampleAndHoldsItsFloor) {
    for (const Scene* s : {&kTsukuba, &kVenus}) {
        LOAD_OR_SKIP(*s, p);
        const Scores ours = daemon_matcher(p, *s, "bm"), sample = opencv_sample_bm(p, *s);
        SCOPED_TRACE(s->left);
        EXPECT_LE(ours.bad2_pct, sample.bad2_pct);
        EXPECT_GE(ours.density_pct, sample.density_pct);
        EXPECT_LE(ours.bad2_pct, s == &kTsukuba ? 25.0 : 30.0);
        EXPECT_GE(ours.density_pct, s == &kTsukuba ? 78.0 : 72.0);
        EXPECT_LE(ours.median_err_px, 0.5);
    }
}

// Measured when written: tsukuba SGBM 16.3 / 89.0 / 0.00, venus 17.4 / 84.4 / 0.19.
TEST(StereoMiddlebury, SemiGlobalMatcherHoldsItsFloor) {
    for (const Scene* s : {&kTsukuba, &kVenus}) {
        LOAD_OR_SKIP(*s, p);
        const Scores ours = daemon_matcher(p, *s, "sgbm");
        SCOPED_TRACE(s->left);
        EXPECT_LE(ours.bad2_pct, s == &kTsukuba ? 18.0 : 19.0);
        EXPECT_GE(ours.density_pct, s == &kTsukuba ? 86.0 : 82.0);
        EXPECT_LE(ours.median_err_px, 0.5);
    }
}
