// Mono ranging as real scenes need it, staged with rendered frames whose true extent is known: print inside the
// object, an object turned in the image, a dim exposure, and scenes in which a class cannot be seen at all.
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "vision/calibration.hpp"
#include "vision/mono_ranger.hpp"

using namespace ranged;

namespace {

constexpr int kWidth = 640, kHeight = 480;
constexpr double kFocalPx = 600;
constexpr int kSuper = 4;  // supersampling: edges are drawn at 4x and area-averaged, so coverage is exact

const cv::Scalar kRed(40, 40, 200);       // BGR
const cv::Scalar kBackground(110, 112, 108);

struct Shape {
    cv::Point2d centre;
    double long_px, short_px;  // side lengths in pixels
    double angle_deg;          // the long side's angle from the image's horizontal
};

std::vector<cv::Point2d> corners(const Shape& s) {
    const double a = s.angle_deg * CV_PI / 180;
    const cv::Point2d u(std::cos(a), std::sin(a)), v(-std::sin(a), std::cos(a));
    const cv::Point2d hu = u * (s.long_px / 2), hv = v * (s.short_px / 2);
    return {s.centre - hu - hv, s.centre + hu - hv, s.centre + hu + hv, s.centre - hu + hv};
}

// A frame: the background with a darker band, the red object with dark print and a white logo inside it
// (kept 14 px inside its outline, as print on a real box is), a lens blur, and noise of sd `noise`; `light`
// scales the scene's radiance (0.25: a quarter of the exposure).
cv::Mat render(const Shape& s, double light = 1.0, double noise = 2.0, bool print = true) {
    cv::Mat big(kHeight * kSuper, kWidth * kSuper, CV_8UC3, kBackground);
    cv::rectangle(big, cv::Rect(0, 300 * kSuper, kWidth * kSuper, 60 * kSuper), cv::Scalar(80, 82, 78), cv::FILLED);
    std::vector<cv::Point> poly;
    for (const auto& c : corners(s)) poly.emplace_back(cv::Point(static_cast<int>(std::lround(c.x * kSuper)),
                                                                 static_cast<int>(std::lround(c.y * kSuper))));
    cv::fillConvexPoly(big, poly, kRed);
    if (print) {
        // Print inside: a label band, text and a logo, all clear of the outline by 14 px.
        Shape inner = s;
        inner.long_px -= 28, inner.short_px -= 28;
        const auto ic = corners(inner);
        const cv::Point2d along = (ic[1] - ic[0]) * (1.0 / cv::norm(ic[1] - ic[0]));
        const cv::Point2d across = (ic[3] - ic[0]) * (1.0 / cv::norm(ic[3] - ic[0]));
        auto at = [&](double t, double q) {
            const cv::Point2d p = ic[0] + along * t + across * q;
            return cv::Point(static_cast<int>(p.x * kSuper), static_cast<int>(p.y * kSuper));
        };
        const double L = inner.long_px, S = inner.short_px;
        cv::fillConvexPoly(big, std::vector<cv::Point>{at(0, 0.35 * S), at(L, 0.35 * S), at(L, 0.55 * S), at(0, 0.55 * S)},
                           cv::Scalar(20, 20, 30));
        cv::circle(big, at(0.75 * L, 0.2 * S), static_cast<int>(0.12 * S * kSuper), cv::Scalar(245, 245, 245), cv::FILLED);
        for (int k = 0; k < 5; ++k)
            cv::line(big, at(0.05 * L + k * 0.12 * L, 0.75 * S), at(0.1 * L + k * 0.12 * L, 0.95 * S),
                     cv::Scalar(15, 15, 15), 3 * kSuper);
    }
    cv::Mat img;
    cv::resize(big, img, cv::Size(kWidth, kHeight), 0, 0, cv::INTER_AREA);
    cv::GaussianBlur(img, img, cv::Size(0, 0), 0.8);
    cv::Mat f;
    img.convertTo(f, CV_32FC3, light);
    cv::Mat n(f.size(), CV_32FC3);
    cv::RNG rng(7);
    rng.fill(n, cv::RNG::NORMAL, 0, noise);
    f += n;
    f.convertTo(img, CV_8UC3);
    return img;
}

ObjectClass red_class(DetectMethod method) {
    ObjectClass c;
    c.name = "box";
    c.method = method;
    c.hsv_min = {170, 120, 60};
    c.hsv_max = {10, 255, 255};
    c.size_m = 0.30;
    c.min_area_px = 200;
    c.filter_frames = 1;
    return c;
}

// The distance the ranger reports for one frame, or nullopt.
std::optional<double> range_once(const ObjectClass& c, const cv::Mat& frame, std::string* not_visible = nullptr) {
    MonoRanger r({c});
    r.set_calibration(focal_only_calibration(kFocalPx, {kWidth, kHeight}));
    auto objects = r.process(frame);
    if (not_visible) *not_visible = r.not_visible();
    if (objects.empty()) return std::nullopt;
    return objects.front().distance_m;
}

double truth_m(const ObjectClass& c, double side_px) { return kFocalPx * c.size_m / side_px; }

}  // namespace

TEST(MonoOutline, PrintInsideTheObjectDoesNotShortenIt) {
    // The long side is 0.30 m at 180 px: 1.000 m. Print crosses most rows of the colour mask.
    const Shape s{{320.3, 200.6}, 180, 110, 0};
    for (auto method : {DetectMethod::Hsv, DetectMethod::Difference}) {
        const ObjectClass c = red_class(method);
        const auto d = range_once(c, render(s));
        ASSERT_TRUE(d.has_value());
        EXPECT_NEAR(*d / truth_m(c, 180) - 1, 0, 0.005) << "method " << static_cast<int>(method);
    }
}

TEST(MonoOutline, ATurnedObjectIsMeasuredAlongItsOwnSides) {
    ObjectClass c = red_class(DetectMethod::Hsv);
    for (double angle : {-35.0, 20.0, 30.0}) {
        // The long side, 0.30 m, is the one nearer the image's horizontal: the width.
        const auto d = range_once(c, render({{330, 220}, 200, 120, angle}));
        ASSERT_TRUE(d.has_value()) << angle;
        EXPECT_NEAR(*d / truth_m(c, 200) - 1, 0, 0.01) << angle;
    }
}

TEST(MonoOutline, TheOtherSideTellsWhichSideIsMeasured) {
    // Turned 70 degrees the long side is nearer the vertical; with other_size_m it is still the one measured.
    ObjectClass c = red_class(DetectMethod::Hsv);
    c.other_size_m = 0.18;
    for (double angle : {0.0, 70.0, 90.0, -60.0}) {
        const auto d = range_once(c, render({{320, 230}, 200, 120, angle}));
        ASSERT_TRUE(d.has_value()) << angle;
        EXPECT_NEAR(*d / truth_m(c, 200) - 1, 0, 0.01) << angle;
    }
    // Without it, at 90 degrees the side nearer the horizontal (the short one) is taken as the width.
    c.other_size_m.reset();
    const auto d = range_once(c, render({{320, 230}, 200, 120, 90}));
    ASSERT_TRUE(d.has_value());
    EXPECT_NEAR(*d / truth_m(c, 120) - 1, 0, 0.01);
}

TEST(MonoOutline, ADimSceneIsNotBlind) {
    // A quarter of the exposure: the red box's excess over grey is about 30 levels, the first paper's fixed floor.
    const ObjectClass c = red_class(DetectMethod::Difference);
    const Shape s{{300, 210}, 160, 100, 0};
    std::string why;
    const auto d = range_once(c, render(s, 0.25, 1.5), &why);
    ASSERT_TRUE(d.has_value()) << why;
    EXPECT_NEAR(*d / truth_m(c, 160) - 1, 0, 0.02);
    EXPECT_EQ(why, "");
}

TEST(MonoOutline, AClassThatCannotBeSeenSaysWhy) {
    for (auto method : {DetectMethod::Hsv, DetectMethod::Difference}) {
        const ObjectClass c = red_class(method);
        std::string why;
        // Nearly no light: noise about a black level of 3.
        cv::Mat dark(kHeight, kWidth, CV_8UC3, cv::Scalar(3, 3, 3));
        cv::Mat n(dark.size(), CV_8UC3);
        cv::randu(n, 0, 4);
        dark += n;
        range_once(c, dark, &why);
        EXPECT_NE(why.find("too dark"), std::string::npos) << why;
        // A flat mid-grey: a covered or fogged lens.
        range_once(c, cv::Mat(kHeight, kWidth, CV_8UC3, cv::Scalar(128, 128, 128)), &why);
        EXPECT_NE(why.find("too flat"), std::string::npos) << why;
        // Blown out to white but for a dark corner.
        cv::Mat white(kHeight, kWidth, CV_8UC3, cv::Scalar(255, 255, 255));
        cv::rectangle(white, cv::Rect(0, 0, 200, 200), cv::Scalar(60, 60, 60), cv::FILLED);
        range_once(c, white, &why);
        EXPECT_NE(why.find("too bright"), std::string::npos) << why;
        EXPECT_NE(why.find("class 'box'"), std::string::npos) << why;
        // A normal scene without the object is simply empty: not a fault.
        cv::Mat scene = render({{320, 240}, 150, 90, 0});
        cv::rectangle(scene, cv::Rect(200, 150, 260, 180), kBackground, cv::FILLED);
        EXPECT_FALSE(range_once(c, scene, &why).has_value());
        EXPECT_EQ(why, "");
    }
}

namespace {

// The box of `s` (no print) standing on a shelf of a darker red, inside the class's colour range too: the
// colour mask holds both as one blob, more than twice the object's height; only the step in brightness
// between them (a strong edge) parts them.
cv::Mat on_a_red_shelf(const Shape& s) {
    cv::Mat img = render(s, 1.0, 2.0, false);
    const int bottom = static_cast<int>(std::lround(s.centre.y + s.short_px / 2));
    cv::rectangle(img, cv::Rect(static_cast<int>(s.centre.x - s.long_px / 2 - 60), bottom,
                                static_cast<int>(s.long_px + 120), 120), cv::Scalar(45, 40, 140), cv::FILLED);
    return img;
}

}  // namespace

TEST(MonoShape, AShapeSetPartsTheObjectFromItsColourBesideIt) {
    ObjectClass c = red_class(DetectMethod::Hsv);
    c.other_size_m = 0.18;
    const Shape s{{320, 200}, 180, 108, 0};
    const cv::Mat img = on_a_red_shelf(s);
    // Without a shape the box and the shelf are one blob, measured as one: too wide, too near.
    const auto merged = range_once(c, img);
    ASSERT_TRUE(merged.has_value());
    EXPECT_LT(*merged, 0.9 * truth_m(c, 180));
    c.shape = ObjectShape::Rectangle;
    const auto parted = range_once(c, img);
    ASSERT_TRUE(parted.has_value());
    EXPECT_NEAR(*parted / truth_m(c, 180) - 1, 0, 0.01);
}

TEST(MonoShape, ABlobOfTheColourButNotTheShapeIsNeverTheClass) {
    ObjectClass c = red_class(DetectMethod::Hsv);
    cv::Mat disc = render({{320, 240}, 10, 10, 0}, 1.0, 2.0, false);
    cv::circle(disc, {320, 240}, 70, kRed, cv::FILLED, cv::LINE_AA);
    c.shape = ObjectShape::Rectangle;
    EXPECT_FALSE(range_once(c, disc).has_value());
    c.shape = ObjectShape::Ellipse;
    EXPECT_TRUE(range_once(c, disc).has_value());
    // And a rectangle is no ellipse.
    EXPECT_FALSE(range_once(c, render({{320, 240}, 180, 110, 0})).has_value());
}

TEST(MonoShape, AClassLooksOnlyInItsRegion) {
    ObjectClass c = red_class(DetectMethod::Hsv);
    const cv::Mat img = render({{480, 240}, 120, 80, 0});
    EXPECT_TRUE(range_once(c, img).has_value());
    c.region_px = {{0, 0}, {320, 0}, {320, 480}, {0, 480}};  // the left half; the box is on the right
    EXPECT_FALSE(range_once(c, img).has_value());
    c.region_px = {{400, 0}, {640, 0}, {640, 480}, {400, 480}};
    EXPECT_TRUE(range_once(c, img).has_value());
}

namespace {

ObjectClass edges_class() {
    ObjectClass c = red_class(DetectMethod::Edges);
    c.shape = ObjectShape::Rectangle;
    c.other_size_m = 0.18;
    return c;
}

}  // namespace

TEST(MonoEdges, AnObjectIsItsOutlineOfEdgesWithPrintInsideAndTurned) {
    // No colour is known to method edges: the outline of strong edges, with print inside it, is the object.
    const ObjectClass c = edges_class();
    for (double angle : {0.0, 25.0, -40.0, 70.0}) {
        const auto d = range_once(c, render({{320.4, 210.7}, 200, 120, angle}));
        ASSERT_TRUE(d.has_value()) << angle;
        EXPECT_NEAR(*d / truth_m(c, 200) - 1, 0, 0.01) << angle;
    }
}

TEST(MonoEdges, ADimSceneStillHasItsOutline) {
    const ObjectClass c = edges_class();
    std::string why;
    const auto d = range_once(c, render({{300, 210}, 180, 108, 10}, 0.25, 1.5), &why);
    ASSERT_TRUE(d.has_value()) << why;
    EXPECT_NEAR(*d / truth_m(c, 180) - 1, 0, 0.02);
    EXPECT_EQ(why, "");
}

TEST(MonoEdges, AThinThingTouchingTheObjectIsNotPartOfIt) {
    // A cable across the background runs into the box's side: its edges join the box's outline, which is then
    // no rectangle until the opening takes the cable off.
    const ObjectClass c = edges_class();
    const Shape s{{320, 220}, 200, 120, 0};
    cv::Mat img = render(s);
    cv::line(img, {0, 100}, {221, 230}, cv::Scalar(20, 20, 20), 3);
    const auto d = range_once(c, img);
    ASSERT_TRUE(d.has_value());
    EXPECT_NEAR(*d / truth_m(c, 200) - 1, 0, 0.01);
}

TEST(MonoEdges, NoShapeNoObject) {
    // A disc and an empty scene are not a 0.30 x 0.18 m rectangle.
    const ObjectClass c = edges_class();
    cv::Mat scene = render({{320, 240}, 150, 90, 0}, 1.0, 2.0, false);
    cv::rectangle(scene, cv::Rect(200, 150, 260, 180), kBackground, cv::FILLED);
    EXPECT_FALSE(range_once(c, scene).has_value());
    cv::circle(scene, {320, 240}, 70, kRed, cv::FILLED);
    EXPECT_FALSE(range_once(c, scene).has_value());
    // A scene with no picture says so.
    std::string why;
    range_once(c, cv::Mat(kHeight, kWidth, CV_8UC3, cv::Scalar(128, 128, 128)), &why);
    EXPECT_NE(why.find("too flat"), std::string::npos) << why;
}

TEST(MonoEdges, AnOutlineCutByTheSearchedAreaIsSaid) {
    // A grey card on a darker wall, 1280x720 (searched at half resolution), running off the image's left edge; then
    // whole in the image but cut by the class's region.
    ObjectClass c = edges_class();
    c.size_m = 0.30, c.other_size_m = 0.20;
    auto scene = [](cv::Rect card) {
        cv::Mat img(720, 1280, CV_8UC3, cv::Scalar(70, 72, 68));
        cv::rectangle(img, card, cv::Scalar(170, 170, 170), cv::FILLED);
        cv::GaussianBlur(img, img, cv::Size(0, 0), 0.8);
        cv::Mat n(img.size(), CV_8UC3);
        cv::randn(n, 0, 2);
        img += n;
        return img;
    };
    auto objects = [&](const ObjectClass& cls, const cv::Mat& img) {
        MonoRanger r({cls});
        r.set_calibration(focal_only_calibration(kFocalPx, {img.cols, img.rows}));
        return r.process(img);
    };
    // 300 x 200 px with 40 px of its left side beyond the edge: still a 1.5 : 1 rectangle within 30 %.
    auto cut = objects(c, scene({-40, 260, 300, 200}));
    ASSERT_EQ(cut.size(), 1u);
    EXPECT_TRUE(cut[0].cut_off);
    auto whole = objects(c, scene({400, 260, 300, 200}));
    ASSERT_EQ(whole.size(), 1u);
    EXPECT_FALSE(whole[0].cut_off);
    ASSERT_TRUE(whole[0].distance_m.has_value());
    EXPECT_NEAR(*whole[0].distance_m / (kFocalPx * 0.30 / 300) - 1, 0, 0.01);
    // A small card cut by the top edge (16 x 40 px of it in view): clutter along an image's edge closes rectangles like
    // it, and a zone would take each as in it; under 24 px a side a cut-off outline is no object.
    auto small_cut = objects(c, scene({600, -12, 16, 52}));
    EXPECT_TRUE(small_cut.empty());
    // The region's box ends 30 px inside the card's right side: what is searched holds a cut card.
    c.region_px = {{0, 0}, {670, 0}, {670, 719}, {0, 719}};
    auto in_region = objects(c, scene({400, 260, 300, 200}));
    ASSERT_EQ(in_region.size(), 1u);
    EXPECT_TRUE(in_region[0].cut_off);
}

TEST(MonoEdges, TheImagesOwnBorderIsNoObject) {
    // A letterboxed frame (dark rows and columns round the picture, as hallway.mpg has): its inner edge closes
    // against the image's edge into a rectangle of the whole frame, with an aspect within the class's. Not an object.
    ObjectClass c = edges_class();
    c.size_m = 0.30, c.other_size_m = 0.23;
    cv::Mat img(kHeight, kWidth, CV_8UC3, cv::Scalar(120, 122, 118));
    cv::rectangle(img, cv::Rect(0, 0, kWidth, kHeight), cv::Scalar(5, 5, 5), 6);
    cv::Mat n(img.size(), CV_8UC3);
    cv::randn(n, 0, 2);
    img += n;
    EXPECT_FALSE(range_once(c, img).has_value());
}
