// The stereo ranger's search plan (search = "needed"): zones matched at half resolution over the whole window
// and refined at full resolution near their thresholds, objects refined around their own disparity. Pairs are
// made here with a known disparity: an ideal rectified rig (no distortion, identity rectification), a textured
// fronto-parallel plane shifted by f * B / Z between the views, and a textured box in front of it.
#include <gtest/gtest.h>

#include <cmath>
#include <optional>
#include <string>

#include <opencv2/imgproc.hpp>

#include "vision/stereo_ranger.hpp"

namespace {

using ranged::StereoConfig;
using ranged::StereoRanger;
using ranged::ZoneConfig;

constexpr double kF = 700, kB = 0.06;  // the synthesized recordings' rig: f * B = 42 px m
const cv::Size kSize(640, 480);

ranged::StereoCalibration ideal_rig() {
    ranged::StereoCalibration c;
    c.image_size = kSize;
    const double cx = kSize.width / 2.0, cy = kSize.height / 2.0;
    c.M1 = (cv::Mat_<double>(3, 3) << kF, 0, cx, 0, kF, cy, 0, 0, 1);
    c.M2 = c.M1.clone();
    c.D1 = cv::Mat::zeros(1, 5, CV_64F);
    c.D2 = cv::Mat::zeros(1, 5, CV_64F);
    c.R1 = cv::Mat::eye(3, 3, CV_64F);
    c.R2 = cv::Mat::eye(3, 3, CV_64F);
    c.P1 = (cv::Mat_<double>(3, 4) << kF, 0, cx, 0, 0, kF, cy, 0, 0, 0, 1, 0);
    c.P2 = (cv::Mat_<double>(3, 4) << kF, 0, cx, -kF * kB, 0, kF, cy, 0, 0, 0, 1, 0);
    c.file = "ideal rig";
    return c;
}

// Grey texture of blurred noise (a speckled, matte surface), as BGR.
cv::Mat texture(cv::Size size, int seed) {
    cv::Mat t(size, CV_8U);
    cv::RNG rng(static_cast<uint64_t>(seed));
    rng.fill(t, cv::RNG::UNIFORM, 0, 256);
    cv::GaussianBlur(t, t, cv::Size(0, 0), 1.2);
    cv::Mat bgr;
    cv::cvtColor(t, bgr, cv::COLOR_GRAY2BGR);
    return bgr;
}

// The view of a texture on a plane at disparity d: left(x) = T(x + margin), right(x) = T(x + margin + d).
void plane(const cv::Mat& t, double d, cv::Mat& left, cv::Mat& right) {
    const double margin = 64;
    const cv::Mat shift_l = (cv::Mat_<double>(2, 3) << 1, 0, -margin, 0, 1, 0);
    const cv::Mat shift_r = (cv::Mat_<double>(2, 3) << 1, 0, -(margin + d), 0, 1, 0);
    cv::warpAffine(t, left, shift_l, kSize, cv::INTER_LINEAR);
    cv::warpAffine(t, right, shift_r, kSize, cv::INTER_LINEAR);
}

struct Pair {
    cv::Mat left, right;
};

// A far wall at wall_m, and optionally a box (its own texture) at box_m over `box` of the left view.
Pair scene(double wall_m, std::optional<double> box_m = std::nullopt, cv::Rect box = {270, 190, 100, 100}) {
    Pair p;
    const cv::Size wide(kSize.width + 256, kSize.height);
    plane(texture(wide, 1), kF * kB / wall_m, p.left, p.right);
    if (box_m) {
        cv::Mat bl, br;
        const double d = kF * kB / *box_m;
        plane(texture(wide, 2), d, bl, br);
        bl(box).copyTo(p.left(box));
        // The box's points at left x are at x - d on the right.
        const int dx = static_cast<int>(std::lround(d));
        const cv::Rect rbox = box - cv::Point(dx, 0);
        br(rbox).copyTo(p.right(rbox));
    }
    return p;
}

ZoneConfig stereo_zone(double distance_m, double hysteresis_m = 0.05) {
    ZoneConfig z;
    z.name = "near";
    z.source = ranged::ZoneSource::Stereo;
    z.distance_m = distance_m;
    z.hysteresis_m = hysteresis_m;
    z.region_px = {{200, 120}, {440, 120}, {440, 360}, {200, 360}};
    z.min_area_px = 400;
    return z;
}

StereoConfig stereo_config(const std::string& search = "needed", int threads = 1) {
    StereoConfig c;  // the daemon's defaults: BM, 96 disparities, block 15
    c.search = search;
    c.threads = threads;
    return c;
}

std::optional<double> zone_depth(StereoRanger& r, const Pair& p) { return r.process(p.left, p.right).zone_depth_m[0]; }

// A quarter pixel of disparity, in depth, at z: the synthesized depth bound of the stereo tests.
double bound_m(double z) { return z * z / (kF * kB) * 0.25; }

}  // namespace

TEST(StereoSearch, PlanSaysWhichRegionRunsAtWhichResolution) {
    StereoRanger r(stereo_config(), ideal_rig(), {}, {stereo_zone(1.0), stereo_zone(1.0, 0.005)});
    ASSERT_EQ(r.plans().size(), 2u);
    const auto& half = r.plans()[0];
    EXPECT_TRUE(half.refine);
    EXPECT_EQ(half.coarse.scale, 2);
    EXPECT_EQ(half.coarse.lo_px(), 0);  // the coarse pass keeps the whole configured window
    EXPECT_GE(half.coarse.hi_px(), 96);
    // The fine window holds the trip and the release distance's disparities (42 and 40 px), and no more
    // than the configured window.
    EXPECT_LT(half.fine.lo_px(), 40);
    EXPECT_GT(half.fine.hi_px(), 42);
    EXPECT_LE(half.fine.hi_px(), 96);
    EXPECT_EQ(half.fine.num_disparities % 16, 0);
    // Hysteresis of 5 mm: half resolution's 13 mm error at 1 m is too coarse, the region runs at full.
    EXPECT_FALSE(r.plans()[1].refine);
    EXPECT_EQ(r.plans()[1].coarse.scale, 1);
    const auto lines = r.describe_plan();
    ASSERT_EQ(lines.size(), 2u);
    EXPECT_NE(lines[0].find("half resolution"), std::string::npos) << lines[0];
    EXPECT_NE(lines[0].find("0.95-1.10 m"), std::string::npos) << lines[0];
    EXPECT_NE(lines[1].find("full resolution"), std::string::npos) << lines[1];
    // search = "full" is the whole window at full resolution everywhere.
    StereoRanger full(stereo_config("full"), ideal_rig(), {}, {stereo_zone(1.0)});
    EXPECT_FALSE(full.plans()[0].refine);
    EXPECT_EQ(full.plans()[0].coarse.scale, 1);
}

TEST(StereoSearch, ThresholdsWrittenAtRunTimeMoveTheRefinedWindow) {
    StereoRanger r(stereo_config(), ideal_rig(), {}, {stereo_zone(1.0)});
    r.set_zone_thresholds(0, 0.6, 0.05);
    const auto& p = r.plans()[0];
    EXPECT_TRUE(p.refine);
    EXPECT_LT(p.fine.lo_px(), 42 / 0.65);
    EXPECT_GT(p.fine.hi_px(), 42 / 0.6);
    // Near enough that the trip distance's disparity is at the window's end: the fine window stays inside it.
    r.set_zone_thresholds(0, 0.45, 0.05);
    EXPECT_LE(r.plans()[0].fine.hi_px(), 96);
}

// A textured surface beyond the zone must not read as near: planes at 1.5x, 3x and 10x the zone's distance give
// no alarm (a depth beyond the release distance, or none), with one thread or two.
TEST(StereoSearch, TexturedPlanesBeyondTheZoneNeverReadAsNear) {
    for (int threads : {1, 2}) {
        StereoRanger r(stereo_config("needed", threads), ideal_rig(), {}, {stereo_zone(1.0)});
        for (double k : {1.5, 3.0, 10.0}) {
            SCOPED_TRACE("plane at " + std::to_string(k) + " x 1.0 m, threads " + std::to_string(threads));
            const auto d = zone_depth(r, scene(k * 1.0));
            if (d) {
                EXPECT_GT(*d, 1.05);
                EXPECT_NEAR(*d, k, 3 * bound_m(k) * 2);  // half resolution: twice the full-resolution bound
            }
        }
    }
}

TEST(StereoSearch, ANearBoxInFrontOfAFarTexturedWallIsSeen) {
    StereoRanger r(stereo_config(), ideal_rig(), {}, {stereo_zone(1.0)});
    for (double box_m : {0.6, 0.8, 0.95}) {
        SCOPED_TRACE("box at " + std::to_string(box_m) + " m before a wall at 10 m");
        const auto d = zone_depth(r, scene(10.0, box_m));
        ASSERT_TRUE(d);
        EXPECT_LT(*d, 1.0);
        EXPECT_NEAR(*d, box_m, 1.5 * bound_m(box_m) + 0.01);
    }
}

// Near a threshold the zone is matched again at full resolution: its depth there has the full-resolution
// precision, the same as search = "full" gives.
TEST(StereoSearch, NearTheThresholdTheDepthIsRefinedAtFullResolution) {
    StereoRanger needed(stereo_config(), ideal_rig(), {}, {stereo_zone(1.0)});
    StereoRanger full(stereo_config("full"), ideal_rig(), {}, {stereo_zone(1.0)});
    for (double z : {0.97, 1.0, 1.03, 1.07}) {
        SCOPED_TRACE("plane at " + std::to_string(z) + " m");
        const Pair p = scene(z);
        const auto res = needed.process(p.left, p.right);
        EXPECT_EQ(res.refined_zones, 1);
        ASSERT_TRUE(res.zone_depth_m[0]);
        EXPECT_NEAR(*res.zone_depth_m[0], z, 1.5 * bound_m(z));
        const auto f = zone_depth(full, p);
        ASSERT_TRUE(f);
        EXPECT_NEAR(*res.zone_depth_m[0], *f, 0.005);
    }
    // Far from it, the coarse pass decides alone.
    const Pair far = scene(2.0);
    EXPECT_EQ(needed.process(far.left, far.right).refined_zones, 0);
}

TEST(StereoSearch, ABlankSurfaceIsStillLowValidDisparity) {
    StereoRanger r(stereo_config(), ideal_rig(), {}, {stereo_zone(1.0)});
    const cv::Mat grey(kSize, CV_8UC3, cv::Scalar(128, 128, 128));
    const auto res = r.process(grey, grey);
    EXPECT_TRUE(res.low_valid_disparity);
    EXPECT_FALSE(res.zone_depth_m[0]);
    // and a textured wall at 10 m is not: the coarse pass searches the whole window.
    const Pair wall = scene(10.0);
    EXPECT_FALSE(r.process(wall.left, wall.right).low_valid_disparity);
}

TEST(StereoSearch, TwoThreadsGiveTheOneThreadDepths) {
    StereoRanger one(stereo_config("needed", 1), ideal_rig(), {}, {stereo_zone(1.0)});
    StereoRanger two(stereo_config("needed", 2), ideal_rig(), {}, {stereo_zone(1.0)});
    for (double box_m : {0.7, 1.02, 2.0}) {
        const Pair p = scene(6.0, box_m);
        const auto a = zone_depth(one, p), b = zone_depth(two, p);
        ASSERT_EQ(a.has_value(), b.has_value());
        if (a) {
            EXPECT_NEAR(*a, *b, 0.002 * *a);
        }
    }
}

TEST(StereoSearch, TheWorkIsAFractionOfTheWholeWindowAtFullResolution) {
    StereoRanger needed(stereo_config(), ideal_rig(), {}, {stereo_zone(1.0)});
    StereoRanger full(stereo_config("full"), ideal_rig(), {}, {stereo_zone(1.0)});
    const Pair p = scene(3.0);
    const long a = needed.process(p.left, p.right).pixel_disparities, b = full.process(p.left, p.right).pixel_disparities;
    EXPECT_LT(a * 5, b) << a << " vs " << b;
}

namespace {

// A red, textured box (the demo class's colour) at box_m in front of a grey wall at 6 m.
Pair red_box_scene(double box_m, cv::Rect box = {280, 200, 80, 80}) {
    Pair p = scene(6.0, box_m, box);
    for (cv::Mat* view : {&p.left, &p.right})
        view->forEach<cv::Vec3b>([&](cv::Vec3b& px, const int* at) {
            const cv::Point q(at[1], at[0]);
            const bool inside = view == &p.left ? box.contains(q)
                                                : box.contains(q + cv::Point(static_cast<int>(std::lround(kF * kB / box_m)), 0));
            if (inside) px = cv::Vec3b(static_cast<uchar>(px[0] / 4), static_cast<uchar>(px[1] / 4),
                                       static_cast<uchar>(120 + px[2] / 2));
        });
    return p;
}

ranged::ObjectClass red_class(std::optional<double> max_distance_m) {
    ranged::ObjectClass c;
    c.name = "red";
    c.hsv_min = {170, 100, 40};
    c.hsv_max = {10, 255, 255};
    c.size_m = 0.2;
    c.max_distance_m = max_distance_m;
    return c;
}

}  // namespace

// An object's depth: half resolution on its box, then full resolution over 16 disparities around it, within
// the stereo tests' bound; beyond its class's max_distance_m it is reported without a distance.
TEST(StereoSearch, AnObjectIsRangedAtFullPrecisionAndOnlyWithinItsRange) {
    StereoRanger any(stereo_config(), ideal_rig(), {red_class(std::nullopt)}, {});
    StereoRanger near(stereo_config(), ideal_rig(), {red_class(2.0)}, {});
    for (double z : {0.6, 1.5, 3.0}) {
        SCOPED_TRACE("box at " + std::to_string(z) + " m");
        const Pair p = red_box_scene(z);
        const auto a = any.process(p.left, p.right), n = near.process(p.left, p.right);
        ASSERT_EQ(a.objects.size(), 1u);
        ASSERT_TRUE(a.objects[0].distance_m);
        EXPECT_NEAR(*a.objects[0].distance_m, z, 1.5 * bound_m(z) + 0.005);
        ASSERT_EQ(n.objects.size(), 1u);
        if (z < 2.0) {
            ASSERT_TRUE(n.objects[0].distance_m);
            EXPECT_NEAR(*n.objects[0].distance_m, z, 1.5 * bound_m(z) + 0.005);
        } else {
            EXPECT_FALSE(n.objects[0].distance_m) << *n.objects[0].distance_m;
        }
    }
}
