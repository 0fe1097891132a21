// Line crossing by segment intersection (the second paper's Ax + By = C test).
#include <gtest/gtest.h>

#include "vision/motion_counter.hpp"

using namespace ranged;

TEST(Segments, CrossingAndNot) {
    EXPECT_TRUE(segments_intersect({0, 5}, {10, 5}, {5, 0}, {5, 10}));
    EXPECT_FALSE(segments_intersect({0, 5}, {4, 5}, {5, 0}, {5, 10}));    // stops short
    EXPECT_FALSE(segments_intersect({0, 15}, {10, 15}, {5, 0}, {5, 10}));  // passes beyond the segment's end
    // A fast object that jumps from far left to far right between two frames is still a crossing.
    EXPECT_TRUE(segments_intersect({-300, 5}, {300, 5}, {5, 0}, {5, 10}));
}
