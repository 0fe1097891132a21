// The run summary's percentiles: in bounded memory, within 1 % of the nearest-rank sample.
#include <gtest/gtest.h>

#include <random>
#include <vector>

#include "common/stats.hpp"

namespace ranged {
namespace {

TEST(DurationHistogram, AgreesWithTheNearestRankWithinOnePercent) {
    std::mt19937 rng(7);
    std::lognormal_distribution<double> frame_ms(-0.7, 0.6);  // about 0.5 ms, a long tail
    std::vector<double> all;
    DurationHistogram h;
    for (int i = 0; i < 200000; ++i) {
        const double ms = frame_ms(rng);
        all.push_back(ms);
        h.add(ms);
    }
    EXPECT_EQ(h.count(), 200000u);
    for (double p : {0.0, 0.01, 0.5, 0.9, 0.99, 0.999, 1.0}) {
        const double exact = percentile(all, p);
        EXPECT_NEAR(h.percentile(p), exact, 0.01 * exact) << p;
    }
    EXPECT_DOUBLE_EQ(h.percentile(0.0), percentile(all, 0.0));  // the smallest and largest exactly
    EXPECT_DOUBLE_EQ(h.percentile(1.0), percentile(all, 1.0));
}

TEST(DurationHistogram, EdgesAndEmpty) {
    DurationHistogram h;
    EXPECT_EQ(h.percentile(0.5), 0.0);
    h.add(0.0);
    h.add(1e9);  // beyond the last bin: still counted, the maximum exact
    h.add(2.0);
    EXPECT_EQ(h.percentile(0.0), 0.0);
    EXPECT_NEAR(h.percentile(0.5), 2.0, 0.02);
    EXPECT_EQ(h.percentile(1.0), 1e9);
}

}  // namespace
}  // namespace ranged
