// The tracker and the line counts of MotionCounter, driven end to end with synthetic frames: a static grey
// background, then bright filled squares that move. (test_motion.cpp covers segments_intersect alone.)
#include <gtest/gtest.h>

#include <algorithm>
#include <set>
#include <string>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "vision/motion_counter.hpp"

using namespace ranged;

namespace {

constexpr int kWidth = 320, kHeight = 240;
constexpr int kHalf = 20;  // squares of 40 x 40 px: 1600 px, well above min_area_px (400)

using Scene = std::vector<cv::Point>;  // the centres of the squares in one frame

cv::Mat draw(const Scene& centres) {
    cv::Mat img(kHeight, kWidth, CV_8UC3, cv::Scalar(90, 90, 90));
    for (const auto& c : centres)
        cv::rectangle(img, cv::Rect(c.x - kHalf, c.y - kHalf, 2 * kHalf, 2 * kHalf), cv::Scalar(235, 235, 235),
                      cv::FILLED);
    return img;
}

// The config's defaults but for a fixed, slow learning rate: the default (1 / frames seen) absorbs a square
// that lingers over the same pixels into the background within a few frames of a short warm-up, and the
// jitter tests keep one there on purpose.
MotionConfig test_config() {
    MotionConfig c;
    c.enabled = true;
    c.learning_rate = 0.002;
    return c;
}

LineConfig line(const std::string& name, PointPx from, PointPx to, double band = 4) {
    return {name, from, to, band};
}

// A line down the middle of the frame. Its 'in' side is where (to - from) x (p - from) > 0: for a line drawn
// top to bottom that is x < 160, so a crossing left to right counts out and right to left counts in.
LineConfig middle(double band = 4) { return line("door", {160, 20}, {160, 220}, band); }

// The background first, so MOG2 has learnt it before anything moves. (The very first frame is all
// foreground to MOG2 and makes a short-lived track: the tests never assume which ids are handed out.)
void warm_up(MotionCounter& m) {
    for (int i = 0; i < 10; ++i) m.process(draw({}));
    ASSERT_TRUE(m.tracks().empty());
}

// One square moving along y = `y` from x = `from` to x = `to` (both included), `step` px per frame.
std::vector<Scene> walk(int from, int to, int y, int step = 8) {
    std::vector<Scene> frames;
    const int dir = to >= from ? 1 : -1;
    for (int x = from; dir * (to - x) >= 0; x += dir * step) frames.push_back({{x, y}});
    return frames;
}

// Plays the frames; returns the tracks seen after each one.
std::vector<std::vector<MotionTrack>> play(MotionCounter& m, const std::vector<Scene>& frames) {
    std::vector<std::vector<MotionTrack>> seen;
    for (const auto& f : frames) {
        m.process(draw(f));
        seen.push_back(m.tracks());
    }
    return seen;
}

// The frames of several scenes shown at once (each square in its own list), frame by frame.
std::vector<Scene> together(const std::vector<Scene>& a, const std::vector<Scene>& b) {
    std::vector<Scene> out;
    for (size_t k = 0; k < std::max(a.size(), b.size()); ++k) {
        Scene s;
        if (k < a.size()) s.insert(s.end(), a[k].begin(), a[k].end());
        if (k < b.size()) s.insert(s.end(), b[k].begin(), b[k].end());
        out.push_back(s);
    }
    return out;
}

std::vector<Scene> operator+(std::vector<Scene> a, const std::vector<Scene>& b) {
    a.insert(a.end(), b.begin(), b.end());
    return a;
}

void expect_counts(const MotionCounter& m, size_t line_index, uint32_t in, uint32_t out) {
    const auto c = m.counts().at(line_index);
    EXPECT_EQ(c.in, in) << c.name;
    EXPECT_EQ(c.out, out) << c.name;
}

}  // namespace

TEST(MotionTracker, OneMovingObjectKeepsOneIdAndIsFollowed) {
    MotionCounter m({}, test_config());
    ASSERT_NO_FATAL_FAILURE(warm_up(m));
    const auto frames = walk(60, 260, 120);
    const auto seen = play(m, frames);
    ASSERT_EQ(seen[0].size(), 1u);
    EXPECT_FALSE(seen[0][0].confirmed);  // seen once: not yet a track to count with (confirm_frames 2)
    const int id = seen[0][0].id;
    for (size_t k = 1; k < seen.size(); ++k) {
        SCOPED_TRACE("frame " + std::to_string(k));
        ASSERT_EQ(seen[k].size(), 1u);
        EXPECT_EQ(seen[k][0].id, id);
        EXPECT_TRUE(seen[k][0].confirmed);
        // The anchor is the square's centre (measured at half scale: within a pixel or two).
        EXPECT_NEAR(seen[k][0].anchor.x, frames[k][0].x, 2.0);
        EXPECT_NEAR(seen[k][0].anchor.y, frames[k][0].y, 2.0);
        EXPECT_NEAR(seen[k][0].bbox.width, 2 * kHalf, 3);
    }
}

TEST(MotionTracker, ATrackThatLeavesIsForgottenAndANewObjectGetsANewId) {
    MotionCounter m({}, test_config());
    ASSERT_NO_FATAL_FAILURE(warm_up(m));
    const auto first = play(m, walk(60, 140, 120));
    const int first_id = first.back().at(0).id;
    // Gone from view: tracks() lists only tracks seen in this frame.
    for (int i = 0; i < 10; ++i) m.process(draw({}));
    EXPECT_TRUE(m.tracks().empty());
    const auto second = play(m, walk(200, 260, 60));
    ASSERT_EQ(second.back().size(), 1u);
    EXPECT_NE(second.back()[0].id, first_id);
}

TEST(MotionTracker, CrossingLeftToRightCountsOneOut) {
    MotionCounter m({middle()}, test_config());
    ASSERT_NO_FATAL_FAILURE(warm_up(m));
    play(m, walk(60, 260, 120));
    expect_counts(m, 0, 0, 1);
}

TEST(MotionTracker, CrossingRightToLeftCountsOneIn) {
    MotionCounter m({middle()}, test_config());
    ASSERT_NO_FATAL_FAILURE(warm_up(m));
    play(m, walk(260, 60, 120));
    expect_counts(m, 0, 1, 0);
}

TEST(MotionTracker, ProcessReturnsTheCountsAsTheyChange) {
    MotionCounter m({middle()}, test_config());
    ASSERT_NO_FATAL_FAILURE(warm_up(m));
    uint32_t outs_seen = 0;
    for (const auto& f : walk(60, 260, 120)) {
        const auto r = m.process(draw(f));
        ASSERT_EQ(r.size(), 1u);
        EXPECT_EQ(r[0].name, "door");
        EXPECT_GE(r[0].out, outs_seen);  // never goes back
        outs_seen = r[0].out;
    }
    EXPECT_EQ(outs_seen, 1u);
}

TEST(MotionTracker, OneTrackCrossingAndComingBackCountsOutThenIn) {
    MotionCounter m({middle()}, test_config());
    ASSERT_NO_FATAL_FAILURE(warm_up(m));
    const auto seen = play(m, walk(60, 240, 120) + walk(232, 80, 120));
    std::set<int> ids;
    for (const auto& tracks : seen)
        for (const auto& t : tracks) ids.insert(t.id);
    EXPECT_EQ(ids.size(), 1u);  // the turn does not lose the track
    expect_counts(m, 0, 1, 1);
}

TEST(MotionTracker, JitterInsideTheBandIsNotCounted) {
    // A person standing in the doorway: the centre wobbles across the line but stays within the band
    // (8 px): no count at all, however often it wobbles.
    MotionCounter m({middle(8)}, test_config());
    ASSERT_NO_FATAL_FAILURE(warm_up(m));
    std::vector<Scene> frames = walk(100, 156, 120);
    for (int i = 0; i < 12; ++i) frames.push_back({{i % 2 == 0 ? 164 : 156, 120}});
    play(m, frames);
    expect_counts(m, 0, 0, 0);
    // Back out of the band on the side it came from: still no crossing.
    play(m, walk(148, 100, 120));
    expect_counts(m, 0, 0, 0);
}

TEST(MotionTracker, JitterAroundTheLineCountsACrossingOnce) {
    // Wobbling in the band before and after the crossing, and even back into the band from the far side,
    // is one passage: one count.
    MotionCounter m({middle(8)}, test_config());
    ASSERT_NO_FATAL_FAILURE(warm_up(m));
    std::vector<Scene> frames = walk(100, 156, 120);
    for (int i = 0; i < 8; ++i) frames.push_back({{i % 2 == 0 ? 164 : 156, 120}});
    frames = frames + walk(172, 188, 120);  // out of the band on the far side: the crossing
    // Back into the band and out again on the far side, eight times: no new decision.
    for (int i = 0; i < 8; ++i) frames.push_back({{i % 2 == 0 ? 164 : 172, 120}});
    frames = frames + walk(180, 260, 120);
    play(m, frames);
    expect_counts(m, 0, 0, 1);
}

TEST(MotionTracker, TwoObjectsAtOnceKeepTheirOwnIdsAndCounts) {
    // Two lines, one above the other; one square crosses the upper line left to right while the other
    // crosses the lower one right to left, in the same frames. Each passes the other line's extension (the
    // same x) but not the line itself, which must not count.
    MotionCounter m({line("upper", {160, 20}, {160, 100}), line("lower", {160, 140}, {160, 220})}, test_config());
    ASSERT_NO_FATAL_FAILURE(warm_up(m));
    const auto frames = together(walk(60, 260, 60), walk(260, 60, 180));
    const auto seen = play(m, frames);
    int upper_id = 0, lower_id = 0;
    for (size_t k = 1; k < seen.size(); ++k) {
        SCOPED_TRACE("frame " + std::to_string(k));
        ASSERT_EQ(seen[k].size(), 2u);
        for (const auto& t : seen[k]) {
            int& id = t.anchor.y < 120 ? upper_id : lower_id;
            if (id == 0) id = t.id;
            EXPECT_EQ(t.id, id);  // neither object takes the other's id, even where their x are equal
        }
    }
    EXPECT_NE(upper_id, lower_id);
    expect_counts(m, 0, 0, 1);  // upper: the left-to-right square
    expect_counts(m, 1, 1, 0);  // lower: the right-to-left one
}

TEST(MotionTracker, PassingBeyondTheEndOfALineIsNotACrossing) {
    MotionCounter m({line("short", {160, 20}, {160, 80})}, test_config());
    ASSERT_NO_FATAL_FAILURE(warm_up(m));
    play(m, walk(60, 260, 180));
    expect_counts(m, 0, 0, 0);
}

TEST(MotionTracker, SetCountsRestoresByNameAndIgnoresUnknownNames) {
    MotionCounter m({line("a", {10, 0}, {10, 100}), line("b", {20, 0}, {20, 100}), line("c", {30, 0}, {30, 100})},
                    test_config());
    // Saved in another order, with a line that has since been removed from the config.
    m.set_counts({{"c", 7, 8}, {"removed", 99, 99}, {"a", 3, 4}});
    const auto c = m.counts();
    ASSERT_EQ(c.size(), 3u);  // the config's lines, in the config's order
    EXPECT_EQ(c[0].name, "a");
    EXPECT_EQ(c[0].in, 3u);
    EXPECT_EQ(c[0].out, 4u);
    EXPECT_EQ(c[1].name, "b");  // not in the saved state: starts at zero
    EXPECT_EQ(c[1].in, 0u);
    EXPECT_EQ(c[1].out, 0u);
    EXPECT_EQ(c[2].name, "c");
    EXPECT_EQ(c[2].in, 7u);
    EXPECT_EQ(c[2].out, 8u);
}

TEST(MotionTracker, CountingGoesOnFromRestoredCounts) {
    MotionCounter m({middle()}, test_config());
    m.set_counts({{"door", 41, 17}});
    ASSERT_NO_FATAL_FAILURE(warm_up(m));
    play(m, walk(60, 260, 120));
    expect_counts(m, 0, 41, 18);
}

TEST(MotionTracker, ResetOneLineLeavesTheOthers) {
    MotionCounter m({line("a", {10, 0}, {10, 100}), line("b", {20, 0}, {20, 100})}, test_config());
    m.set_counts({{"a", 1, 2}, {"b", 3, 4}});
    m.reset(1);
    expect_counts(m, 0, 1, 2);
    expect_counts(m, 1, 0, 0);
    m.reset(2);  // no such line: nothing changes
    expect_counts(m, 0, 1, 2);
    m.reset(-1);
    expect_counts(m, 0, 0, 0);
    expect_counts(m, 1, 0, 0);
}

TEST(MotionTracker, CountsAfterAResetStartFromZero) {
    MotionCounter m({line("upper", {160, 20}, {160, 100}), line("lower", {160, 140}, {160, 220})}, test_config());
    ASSERT_NO_FATAL_FAILURE(warm_up(m));
    play(m, together(walk(60, 260, 60), walk(260, 60, 180)));
    expect_counts(m, 0, 0, 1);
    expect_counts(m, 1, 1, 0);

    m.reset(0);
    expect_counts(m, 0, 0, 0);
    expect_counts(m, 1, 1, 0);
    m.reset(-1);
    expect_counts(m, 1, 0, 0);

    // The tracks live on through a reset (it clears counts, not what is in view): the same squares walk
    // back across their lines and each crossing counts once, from zero.
    play(m, together(walk(252, 60, 60), walk(68, 260, 180)));
    expect_counts(m, 0, 1, 0);
    expect_counts(m, 1, 0, 1);
}

TEST(Segments, SymmetricInBothSegmentsAndTheirDirections) {
    const cv::Point2d p1(0, 5), p2(10, 5), q1(5, 0), q2(5, 10);
    EXPECT_TRUE(segments_intersect(p2, p1, q1, q2));
    EXPECT_TRUE(segments_intersect(p1, p2, q2, q1));
    EXPECT_TRUE(segments_intersect(q1, q2, p1, p2));
    EXPECT_TRUE(segments_intersect({0, 0}, {10, 10}, {0, 10}, {10, 0}));  // diagonals
}

TEST(Segments, ParallelAndTouchingAreNotCrossings) {
    EXPECT_FALSE(segments_intersect({0, 0}, {10, 0}, {0, 1}, {10, 1}));   // parallel
    EXPECT_FALSE(segments_intersect({0, 0}, {10, 0}, {2, 0}, {8, 0}));    // collinear, overlapping
    // Ending exactly on the line is not crossing it (the counter's band decides such paths instead).
    EXPECT_FALSE(segments_intersect({0, 5}, {5, 5}, {5, 0}, {5, 10}));
}
