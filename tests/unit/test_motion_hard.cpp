// The hard moments of counting on real footage, staged with synthetic frames: a person seen as two pieces, two
// people who pass through each other in opposite directions, a step over the line and back, the frame an event
// reports, and the scene's single-person size.
#include <gtest/gtest.h>

#include <set>
#include <string>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "vision/motion_counter.hpp"

using namespace ranged;

namespace {

constexpr int kWidth = 320, kHeight = 240;

using Scene = std::vector<cv::Rect>;  // the boxes drawn in one frame

cv::Mat draw(const Scene& boxes) {
    cv::Mat img(kHeight, kWidth, CV_8UC3, cv::Scalar(90, 90, 90));
    for (const auto& b : boxes) cv::rectangle(img, b, cv::Scalar(235, 235, 235), cv::FILLED);
    return img;
}

MotionConfig config(double scale = 0.5) {
    MotionConfig c;
    c.enabled = true;
    c.learning_rate = 0.002;  // as in test_motion_tracker.cpp: nothing is absorbed while it lingers
    c.scale = scale;
    return c;
}

// A line down the middle: crossing left to right counts out, right to left counts in.
LineConfig middle(double band = 4) { return {"door", {160, 10}, {160, 230}, band}; }

void warm_up(MotionCounter& m) {
    for (int i = 0; i < 10; ++i) m.process(draw({}));
}

cv::Rect square(int cx, int cy, int half = 20) { return {cx - half, cy - half, 2 * half, 2 * half}; }

std::set<int> ids_seen(const std::vector<std::vector<MotionTrack>>& seen) {
    std::set<int> ids;
    for (const auto& f : seen)
        for (const auto& t : f) ids.insert(t.id);
    return ids;
}

}  // namespace

TEST(MotionHard, APersonSeenAsTwoPiecesIsOneTrackAndOneCount) {
    // A shirt and trousers with a band between them that the background swallows (10 px, wider than the
    // closing at full resolution joins): two blobs, one above the other.
    MotionCounter m({middle()}, config(1.0));
    warm_up(m);
    std::vector<std::vector<MotionTrack>> seen;
    for (int x = 60; x <= 260; x += 8) {
        m.process(draw({{x - 12, 70, 24, 34}, {x - 8, 114, 16, 34}}));
        seen.push_back(m.tracks());
    }
    for (size_t k = 1; k < seen.size(); ++k) EXPECT_EQ(seen[k].size(), 1u) << "frame " << k;
    EXPECT_EQ(ids_seen(seen).size(), 1u);
    EXPECT_EQ(m.counts()[0].out, 1u);
    EXPECT_EQ(m.counts()[0].in, 0u);
}

TEST(MotionHard, TwoPeoplePassingThroughEachOtherKeepTheirIdsAndDirections) {
    // Opposite directions on nearly the same row: their blobs are one while they pass.
    MotionCounter m({middle()}, config());
    warm_up(m);
    std::vector<std::vector<MotionTrack>> seen;
    for (int k = 0; k <= 25; ++k) {
        m.process(draw({square(60 + 8 * k, 110), square(260 - 8 * k, 122)}));
        seen.push_back(m.tracks());
    }
    EXPECT_EQ(m.counts()[0].out, 1u);  // the one going right
    EXPECT_EQ(m.counts()[0].in, 1u);   // the one going left
    // Before and after they met, the same two ids, each on its own side of the other.
    const auto& first = seen[2];
    const auto& last = seen.back();
    ASSERT_EQ(first.size(), 2u);
    ASSERT_EQ(last.size(), 2u);
    auto id_of_left = [](const std::vector<MotionTrack>& ts) { return ts[0].anchor.x < ts[1].anchor.x ? ts[0].id : ts[1].id; };
    auto id_of_right = [](const std::vector<MotionTrack>& ts) { return ts[0].anchor.x < ts[1].anchor.x ? ts[1].id : ts[0].id; };
    EXPECT_EQ(id_of_left(first), id_of_right(last));  // the one going right is now on the right
    EXPECT_EQ(id_of_right(first), id_of_left(last));
}

TEST(MotionHard, AStepOverTheLineAndBackIsNoCrossing) {
    // Someone who stands at the line and leans over it for one frame, then turns back: not a passage.
    MotionCounter m({middle()}, config());
    warm_up(m);
    std::vector<Scene> frames;
    for (int x = 100; x <= 156; x += 8) frames.push_back({square(x, 120)});
    frames.push_back({square(172, 120)});  // one frame beyond the band on the far side
    for (int x = 150; x >= 90; x -= 8) frames.push_back({square(x, 120)});
    for (const auto& f : frames) m.process(draw(f));
    EXPECT_EQ(m.counts()[0].in, 0u);
    EXPECT_EQ(m.counts()[0].out, 0u);
}

TEST(MotionHard, CrossingAndComingBackAreTwoEvents) {
    MotionCounter m({middle()}, config());
    warm_up(m);
    std::vector<CrossingEvent> events;
    for (int x = 60; x <= 240; x += 8) {
        m.process(draw({square(x, 120)}));
        for (auto& e : m.take_events()) events.push_back(e);
    }
    for (int x = 232; x >= 60; x -= 8) {
        m.process(draw({square(x, 120)}));
        for (auto& e : m.take_events()) events.push_back(e);
    }
    ASSERT_EQ(events.size(), 2u);
    EXPECT_FALSE(events[0].in);
    EXPECT_TRUE(events[1].in);
    EXPECT_EQ(events[0].track, events[1].track);
}

TEST(MotionHard, AnEventGivesTheFrameOnWhichItCrossed) {
    // 8 px a frame across x = 160 with a 4 px band: x = 164 is the first frame across the line (inside the band),
    // 172 and 180 beyond it; the count is decided on 180, two frames after the crossing. The frames are numbered
    // as a capture numbers them, with gaps where frames were dropped: the event gives the crossing frame's number.
    MotionCounter m({middle()}, config());
    warm_up(m);
    int64_t index = 100, crossed_at = -1, counted_at = -1, event_frame = -1;
    for (int x = 60; x <= 260; x += 8, index += (x == 172 ? 3 : 1)) {
        m.process(draw({square(x, 120)}), index);
        if (x == 164) crossed_at = index;
        for (auto& e : m.take_events()) counted_at = index, event_frame = e.frame;
    }
    ASSERT_GE(counted_at, 0);
    EXPECT_EQ(event_frame, crossed_at);
    EXPECT_EQ(counted_at, crossed_at + 1 + 3);  // two frames on, one of them three numbers later
}

TEST(SceneScale, LearnsOnePersonsSizeByRowAndInterpolates) {
    SceneScale s(240);
    EXPECT_EQ(s.expected(120).height, 0.0);  // nothing learnt: unknown, never a guess
    // Perspective: 40 px tall near the top (rows 0-29), 80 px near the bottom (rows 210-239); a few outliers
    // (two people as one) do not move the median.
    for (int i = 0; i < 20; ++i) {
        s.learn({100, 0, 20, 40});     // centre row 20: band 0
        s.learn({100, 185, 40, 80});   // centre row 225: band 7
    }
    s.learn({100, 185, 80, 80});
    s.learn({100, 185, 80, 80});
    EXPECT_NEAR(s.expected(15).height, 40, 1e-9);
    EXPECT_NEAR(s.expected(225).height, 80, 1e-9);
    EXPECT_NEAR(s.expected(225).width, 40, 1e-9);
    // Halfway between the two bands' centres (15 and 225): halfway between their sizes.
    EXPECT_NEAR(s.expected(120).height, 60, 1e-9);
    // Beyond the known bands: the nearest band, not an extrapolation.
    EXPECT_NEAR(s.expected(0).height, 40, 1e-9);
    EXPECT_NEAR(s.expected(239).height, 80, 1e-9);
}

TEST(MotionHard, TwoPeopleWhoArriveSideBySideAreCountedTwice) {
    // One blob from the start, so no tracks to share it: the scene's single-person width, learnt from people
    // who walked alone before, says it holds two.
    const LineConfig across{"door", {10, 120}, {310, 120}, 4};
    MotionCounter m({across}, config());
    warm_up(m);
    for (int pass = 0; pass < 2; ++pass) {
        for (int y = 30; y <= 210; y += 6) m.process(draw({square(160, y)}));
        for (int i = 0; i < 10; ++i) m.process(draw({}));  // gone before the next
    }
    ASSERT_GT(m.scene_scale().expected(120).width, 30.0);
    EXPECT_LT(m.scene_scale().expected(120).width, 50.0);
    EXPECT_EQ(m.counts()[0].in, 2u);  // down is "in" for this line (from left to right)
    // Two squares touching side by side: one 80 px wide blob.
    for (int y = 30; y <= 210; y += 6) m.process(draw({square(140, y), square(180, y)}));
    EXPECT_EQ(m.counts()[0].in, 4u);
    EXPECT_EQ(m.counts()[0].out, 0u);
}

TEST(MotionHard, ALargeObjectFollowedAloneIsNotSplitWhenItGrows) {
    // A box that comes nearer grows at the same row: it was followed alone at nearly that width, so it stays one
    // object however its width compares with the people learnt before.
    const LineConfig across{"door", {10, 120}, {310, 120}, 4};
    MotionCounter m({across}, config());
    warm_up(m);
    for (int pass = 0; pass < 2; ++pass) {
        for (int y = 30; y <= 210; y += 6) m.process(draw({square(160, y)}));
        for (int i = 0; i < 10; ++i) m.process(draw({}));
    }
    const uint32_t before = m.counts()[0].in;
    std::set<int> ids;
    int half = 20;
    for (int y = 30; y <= 210; y += 6, half = std::min(half + 3, 60)) {
        m.process(draw({square(160, y, half)}));
        for (const auto& t : m.tracks()) ids.insert(t.id);
    }
    EXPECT_EQ(m.counts()[0].in, before + 1);
    EXPECT_EQ(ids.size(), 1u);
}
