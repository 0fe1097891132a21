// Zone decisions: confirmation, hysteresis, hold, latch, fail-safe output.
#include <gtest/gtest.h>

#include "zones/zone_logic.hpp"

using namespace ranged;

namespace {
ZoneConfig stop_zone() {
    ZoneConfig z;
    z.name = "stop";
    z.distance_m = 0.8;
    z.hysteresis_m = 0.05;
    z.on_delay_frames = 2;
    return z;
}
}  // namespace

TEST(Zone, AlarmsAfterConfirmationFrames) {
    ZoneLogic z(stop_zone());
    EXPECT_FALSE(z.update(0.7, false, 0.0, true).alarm);  // 1st frame below: not yet
    const auto r = z.update(0.7, false, 0.033, true);     // 2nd: alarm
    EXPECT_TRUE(r.alarm);
    EXPECT_FALSE(r.output_on);
}

TEST(Zone, HysteresisHoldsTheAlarmNearTheThreshold) {
    ZoneLogic z(stop_zone());
    z.update(0.7, false, 0.0, true);
    z.update(0.7, false, 0.1, true);
    // Between 0.80 and 0.85: stays in alarm.
    for (int i = 0; i < 10; ++i) EXPECT_TRUE(z.update(0.83, false, 0.2 + i * 0.03, true).alarm);
    z.update(0.9, false, 1.0, true);
    EXPECT_FALSE(z.update(0.9, false, 1.03, true).alarm);
}

TEST(Zone, FlickerAtTheThresholdDoesNotChatter) {
    ZoneLogic z(stop_zone());
    int changes = 0;
    bool last = false;
    for (int i = 0; i < 100; ++i) {
        const double d = (i % 2) ? 0.79 : 0.81;  // one frame below, one frame above, repeated
        const bool a = z.update(d, false, i / 30.0, true).alarm;
        changes += a != last;
        last = a;
    }
    EXPECT_EQ(changes, 0);
}

TEST(Zone, FaultDeEnergizesEvenWithoutAlarm) {
    ZoneLogic z(stop_zone());
    const auto r = z.update(std::nullopt, false, 0, false);
    EXPECT_FALSE(r.alarm);
    EXPECT_FALSE(r.output_on);
    EXPECT_TRUE(z.update(std::nullopt, false, 0.03, true).output_on);
}

TEST(Zone, HoldTimeKeepsTheAlarm) {
    auto c = stop_zone();
    c.hold_ms = 500;
    ZoneLogic z(c);
    z.update(0.5, false, 0.0, true);
    z.update(0.5, false, 0.033, true);  // alarm at 0.033
    EXPECT_TRUE(z.update(2.0, false, 0.1, true).alarm);
    EXPECT_TRUE(z.update(2.0, false, 0.4, true).alarm);
    EXPECT_FALSE(z.update(2.0, false, 0.6, true).alarm);
}

TEST(Zone, LatchNeedsAReset) {
    auto c = stop_zone();
    c.latch = true;
    ZoneLogic z(c);
    z.update(0.5, false, 0.0, true);
    z.update(0.5, false, 0.033, true);
    for (int i = 0; i < 5; ++i) EXPECT_TRUE(z.update(3.0, false, 1 + i, true).alarm);
    z.reset_latch();
    z.update(3.0, false, 10, true);
    EXPECT_FALSE(z.update(3.0, false, 10.1, true).alarm);
}

TEST(Zone, CutOffObjectIsAnIntrusion) {
    ZoneLogic z(stop_zone());
    z.update(3.0, true, 0.0, true);
    EXPECT_TRUE(z.update(3.0, true, 0.033, true).alarm);
}

TEST(ZoneInput, ClassFilterAndRegion) {
    auto c = stop_zone();
    c.objects = {"red"};
    c.region_px = {{0, 0}, {100, 0}, {100, 100}, {0, 100}};
    std::vector<ObjectReport> objs = {
        {1, "red", 0.5, cv::Rect(200, 200, 10, 10), false, std::nullopt, std::nullopt, std::nullopt},   // outside the region
        {2, "blue", 0.4, cv::Rect(10, 10, 10, 10), false, std::nullopt, std::nullopt, std::nullopt},    // other class
        {3, "red", 1.5, cv::Rect(50, 50, 10, 10), false, std::nullopt, std::nullopt, std::nullopt},     // counts
    };
    const auto in = zone_input(c, objs);
    ASSERT_TRUE(in.distance_m);
    EXPECT_DOUBLE_EQ(*in.distance_m, 1.5);
    EXPECT_FALSE(in.intrusion);
}

TEST(Zone, OnDelayInMilliseconds) {
    auto c = stop_zone();
    c.on_delay_ms = 100;
    ZoneLogic z(c);
    EXPECT_FALSE(z.update(0.5, false, 0.000, true).alarm);
    EXPECT_FALSE(z.update(0.5, false, 0.033, true).alarm);  // 2 frames, but only 33 ms
    EXPECT_FALSE(z.update(0.5, false, 0.067, true).alarm);
    EXPECT_TRUE(z.update(0.5, false, 0.100, true).alarm);
}
