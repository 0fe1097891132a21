// Serial framing ($RNG sentence and its NMEA checksum) and the JSON record.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "io/record_format.hpp"

using namespace ranged;

namespace {
Report sample() {
    Report r;
    r.frame = 42;
    r.time_s = 1.4;
    r.latency_ms = 0.8;
    r.nearest_m = 1.2344;
    r.objects.push_back({7, "red", 1.2344, cv::Rect(312, 140, 52, 48), false, std::nullopt, std::nullopt, std::nullopt});
    r.lines.push_back({"door", 3, 1});
    r.lines.push_back({"gate", 2, 5});
    r.zones.push_back({"warn", false, true, 1.2344, false});
    r.zones.push_back({"stop", true, false, 1.2344, true});
    r.faults = fault_bit(Fault::ImageDark) | fault_bit(Fault::StaleFrames);
    return r;
}
}  // namespace

TEST(Serial, ChecksumIsXorOfTheBody) {
    // Known NMEA sentence: $GPGLL,5300.97914,N,00259.98174,E,125926,A*28
    EXPECT_EQ(nmea_checksum("GPGLL,5300.97914,N,00259.98174,E,125926,A"), 0x28);
    EXPECT_EQ(nmea_checksum(""), 0);
}

TEST(Serial, AsciiSentenceFields) {
    const std::string s = format_ascii_sentence(sample());
    // frame 42, nearest 1234 mm, zone bits 0b01 (warn alarms), in 3+2, out 1+5, faults bit0|bit4 = 17
    const std::string body = "RNG,42,1234,1,5,6,17";
    char cs[3];
    std::snprintf(cs, sizeof cs, "%02X", nmea_checksum(body));
    EXPECT_EQ(s, "$" + body + "*" + cs + "\r\n");
}

TEST(Serial, NothingMeasuredLeavesTheFieldEmpty) {
    Report r;
    r.frame = 0;
    const std::string s = format_ascii_sentence(r);
    EXPECT_EQ(s.substr(0, 13), "$RNG,0,,0,0,0");
}

TEST(Record, JsonKeysAndRounding) {
    const auto j = nlohmann::json::parse(format_json_record(sample()));
    EXPECT_EQ(j["frame"], 42);
    EXPECT_DOUBLE_EQ(j["nearest_m"].get<double>(), 1.234);
    EXPECT_EQ(j["objects"][0]["class"], "red");
    EXPECT_EQ(j["objects"][0]["bbox"], nlohmann::json({312, 140, 52, 48}));
    EXPECT_EQ(j["lines"][0]["in"], 3);
    EXPECT_EQ(j["zones"][0]["output"], "off");
    EXPECT_EQ(j["zones"][1]["output"], "on");
    EXPECT_EQ(j["faults"], nlohmann::json({"stale_frames", "image_dark"}));
}

TEST(Record, NullWhenNothingMeasured) {
    Report r;
    const auto j = nlohmann::json::parse(format_json_record(r));
    EXPECT_TRUE(j["nearest_m"].is_null());
    EXPECT_TRUE(j["objects"].empty());
}

TEST(Events, OnTheRecordAndAsOneSentenceEachAfterTheFramesOwn) {
    Report r = sample();
    EXPECT_FALSE(nlohmann::json::parse(format_json_record(r)).contains("events"));  // none: the record as it was
    r.events.push_back({1, false, 17, 42});
    r.events.push_back({0, true, 18, 42});
    const auto j = nlohmann::json::parse(format_json_record(r));
    ASSERT_EQ(j.at("events").size(), 2u);
    EXPECT_EQ(j["events"][0], nlohmann::json({{"line", "gate"}, {"dir", "out"}, {"track", 17}, {"frame", 42}}));
    EXPECT_EQ(j["events"][1]["line"], "door");
    const std::string s = format_ascii_sentence(r);
    const std::string ev = "RNGEV,42,1,out,17";
    char cs[3];
    std::snprintf(cs, sizeof cs, "%02X", nmea_checksum(ev));
    EXPECT_NE(s.find("\r\n$" + ev + "*" + cs + "\r\n"), std::string::npos) << s;
    EXPECT_EQ(s.rfind("$RNG,42,", 0), 0u);
}
