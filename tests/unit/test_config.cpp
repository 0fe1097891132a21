// Config validation: every problem named with its line and key; typos and bad values never pass.
#include <gtest/gtest.h>

#include <algorithm>

#include <nlohmann/json.hpp>

#include "config/config.hpp"
#include "demo_config.hpp"
#include "vision/marker_finder.hpp"

using namespace ranged;

namespace {

const std::string kGood = unit::demo_mono_config("file:/tmp/x.mkv");

bool has_problem(const LoadResult& r, const std::string& key, int line = -1) {
    return std::any_of(r.problems.begin(), r.problems.end(),
                       [&](const ConfigProblem& p) { return p.key == key && (line < 0 || p.line == line); });
}

bool has_problem(const LoadResult& r, const std::string& key, int line, const std::string& message) {
    return std::any_of(r.problems.begin(), r.problems.end(), [&](const ConfigProblem& p) {
        return p.key == key && p.line == line && p.message == message;
    });
}

// The rule of the schema's "rules" whose `field` is `value`, or null.
nlohmann::json schema_rule(const std::string& field, const nlohmann::json& value) {
    static const auto schema = nlohmann::json::parse(config_schema_json());
    for (const auto& rule : schema.at("rules"))
        if (rule.contains(field) && rule.at(field) == value) return rule;
    return nullptr;
}

std::string dump(const LoadResult& r) {
    std::string s;
    for (const auto& p : r.problems) s += p.format() + "\n";
    return s;
}

}  // namespace

TEST(Config, GoodConfigLoadsIntoTypedStructs) {
    const auto r = load_config_text(kGood, "/etc/ranged/ranged.toml");
    ASSERT_TRUE(r.ok()) << dump(r);
    ASSERT_TRUE(r.config.camera);
    EXPECT_EQ(r.config.camera->source, "file:/tmp/x.mkv");
    EXPECT_DOUBLE_EQ(*r.config.camera->focal_px, 600.0);
    ASSERT_EQ(r.config.objects.size(), 1u);
    EXPECT_EQ(r.config.objects[0].hsv_min[0], 170);
    EXPECT_DOUBLE_EQ(r.config.objects[0].size_m, 0.20);
    EXPECT_EQ(r.config.objects[0].dimension, Dimension::Width);
    ASSERT_EQ(r.config.zones.size(), 1u);
    EXPECT_DOUBLE_EQ(r.config.zones[0].hysteresis_m, 0.05);  // schema default
    EXPECT_EQ(r.config.zones[0].on_delay_frames, 2);
    EXPECT_EQ(r.config.faults.stale_ms, 500);
}

TEST(Config, MisspeltKeyIsAnErrorWithSuggestion) {
    std::string text = kGood;
    text.replace(text.find("distance_m = 0.80"), 17, "distanse_m = 0.80");
    const auto r = load_config_text(text, "c.toml");
    EXPECT_TRUE(has_problem(r, "zone.stop.distanse_m", 15)) << dump(r);
    EXPECT_NE(dump(r).find("did you mean \"distance_m\""), std::string::npos) << dump(r);
    // The required key it replaced is also reported.
    EXPECT_TRUE(has_problem(r, "zone.stop.distance_m")) << dump(r);
}

TEST(Config, EveryProblemIsReportedNotJustTheFirst) {
    const auto r = load_config_text(R"(
[camera]
source = "file:/x"
focal_px = -3
[[object]]
name = "b"
hsv_min = [170, 300, 70]
hsv_max = [10, 255, 255]
size_m = 0
[[zone]]
name = "z"
kind = "halt"
distance_m = "near"
)", "c.toml");
    EXPECT_TRUE(has_problem(r, "camera.focal_px", 4)) << dump(r);
    EXPECT_TRUE(has_problem(r, "object.b.hsv_min[1]", 7)) << dump(r);
    EXPECT_TRUE(has_problem(r, "object.b.size_m", 9)) << dump(r);
    EXPECT_TRUE(has_problem(r, "zone.z.kind", 12)) << dump(r);
    EXPECT_TRUE(has_problem(r, "zone.z.distance_m", 13)) << dump(r);
}

TEST(Config, FormatIsFileLineKeyMessage) {
    const auto r = load_config_text("[camera]\nsource = 3\n", "/etc/ranged/ranged.toml");
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.problems[0].format(), "/etc/ranged/ranged.toml:2: camera.source: expected a string");
}

TEST(Config, SyntaxErrorHasItsLine) {
    const auto r = load_config_text("[camera]\nsource = \"x\"\nfocal_px = = 3\n", "c.toml");
    ASSERT_EQ(r.problems.size(), 1u);
    EXPECT_EQ(r.problems[0].line, 3);
    EXPECT_EQ(r.problems[0].key, "(syntax)");
}

TEST(Config, UnknownTablesAndOutputs) {
    const auto r = load_config_text(R"(
[camera]
source = "file:/x"
[camrea]
x = 1
[outputs.serail]
device = "/dev/ttyS0"
)", "c.toml");
    EXPECT_TRUE(has_problem(r, "camrea", 4)) << dump(r);
    EXPECT_TRUE(has_problem(r, "outputs.serail", 6)) << dump(r);
}

TEST(Config, CrossKeyRules) {
    const auto r = load_config_text(R"(
[camera]
source = "file:/x"
[[object]]
name = "a"
hsv_min = [0, 200, 70]
hsv_max = [10, 100, 255]
size_m = 0.2
[[object]]
name = "a"
method = "difference"
size_m = 0.2
[[zone]]
name = "z"
kind = "stop"
distance_m = 1
objects = ["nope"]
gpio_line = 4
)", "c.toml");
    EXPECT_TRUE(has_problem(r, "camera.calibration")) << dump(r);          // objects need calibration
    EXPECT_TRUE(has_problem(r, "object.a.hsv_min", 6)) << dump(r);          // inverted saturation
    EXPECT_TRUE(has_problem(r, "object.a.name", 9)) << dump(r);             // duplicate name
    EXPECT_TRUE(has_problem(r, "zone.z.objects", 17)) << dump(r);           // unknown class
    EXPECT_TRUE(has_problem(r, "zone.z.gpio_line", 18)) << dump(r);         // no [outputs.gpio]
}

TEST(Config, SchemaRulesAreApplied) {
    // The rules across keys that are data come from the schema, with its messages ({value} filled in).
    const auto needs_gpio = schema_rule("if", "zone[].gpio_line");
    const auto unique = schema_rule("unique", "zone[].name");
    const auto refers = schema_rule("refers", "zone[].objects");
    ASSERT_TRUE(needs_gpio.is_object() && unique.is_object() && refers.is_object());
    const auto r = load_config_text(R"(
[camera]
source = "file:/x"
focal_px = 600
[[object]]
name = "box"
method = "difference"
size_m = 0.2
[[zone]]
name = "z"
kind = "stop"
distance_m = 1
gpio_line = 4
[[zone]]
name = "z"
kind = "warn"
distance_m = 2
objects = ["box", "ball"]
)", "c.toml");
    EXPECT_TRUE(has_problem(r, "zone.z.gpio_line", 13, needs_gpio.at("message").get<std::string>())) << dump(r);
    EXPECT_TRUE(has_problem(r, "zone.z.name", 14, "duplicate name \"z\"")) << dump(r);
    EXPECT_EQ(unique.at("message"), "duplicate name \"{value}\"");
    EXPECT_TRUE(has_problem(r, "zone.z.objects", 18, "no [[object]] is named \"ball\"")) << dump(r);
    EXPECT_EQ(r.problems.size(), 3u) << dump(r);  // and every rule is of a kind the loader knows
}

TEST(Config, StereoRules) {
    const auto r = load_config_text(R"(
[stereo]
left = "file:/l"
num_disparities = 100
block_size = 14
)", "c.toml");
    EXPECT_TRUE(has_problem(r, "stereo.num_disparities", 4)) << dump(r);
    EXPECT_TRUE(has_problem(r, "stereo.block_size", 5)) << dump(r);
    EXPECT_TRUE(has_problem(r, "stereo.right")) << dump(r);
    EXPECT_TRUE(has_problem(r, "stereo.calibration")) << dump(r);
}

TEST(Config, CameraOrStereoRequired) {
    const auto r = load_config_text("[motion]\nenabled = true\n", "c.toml");
    EXPECT_TRUE(has_problem(r, "camera")) << dump(r);
}

TEST(Config, PathsAreRelativeToTheConfigFolder) {
    const auto r = load_config_text("[camera]\nsource = \"file:/x\"\ncalibration = \"calib/mono.yaml\"\n",
                                    "/etc/ranged/ranged.toml");
    ASSERT_TRUE(r.ok()) << dump(r);
    EXPECT_EQ(r.config.camera->calibration, "/etc/ranged/calib/mono.yaml");
    EXPECT_EQ(r.config.line_of("camera.calibration"), 3);
}

TEST(Config, EndpointAndEnumValues) {
    const auto r = load_config_text(R"(
[camera]
source = "file:/x"
[outputs.modbus]
tcp = "0.0.0.0:70000"
[outputs.serial]
device = "/dev/ttyS0"
baud = 12345
parity = "mark"
)", "c.toml");
    EXPECT_TRUE(has_problem(r, "outputs.modbus.tcp", 5)) << dump(r);
    EXPECT_TRUE(has_problem(r, "outputs.serial.baud", 8)) << dump(r);
    EXPECT_TRUE(has_problem(r, "outputs.serial.parity", 9)) << dump(r);
}

TEST(Config, LinesNeedMotionAndTwoPoints) {
    const auto r = load_config_text(R"(
[camera]
source = "file:/x"
[[line]]
name = "door"
from_px = [10, 10]
to_px = [10, 10]
)", "c.toml");
    EXPECT_TRUE(has_problem(r, "line.door.to_px")) << dump(r);
    EXPECT_TRUE(has_problem(r, "motion.enabled")) << dump(r);
}

TEST(Config, MissingFileIsAProblemNotACrash) {
    const auto r = load_config("/nonexistent/ranged.toml");
    ASSERT_EQ(r.problems.size(), 1u);
    EXPECT_EQ(r.problems[0].key, "(file)");
}

// The marker dictionaries the daemon knows are the schema's (rangecfg reads their sizes from there).
TEST(Config, MarkerDictionariesAreTheSchemas) {
    const auto schema = nlohmann::json::parse(config_schema_json());
    const auto& listed = schema.at("marker_dictionaries");
    const auto& values = schema.at("tables").at("object").at("keys").at("marker_dictionary").at("values");
    ASSERT_EQ(listed.size(), marker_dictionaries().size());
    ASSERT_EQ(values.size(), marker_dictionaries().size());
    for (size_t i = 0; i < marker_dictionaries().size(); ++i) {
        const auto& d = marker_dictionaries()[i];
        EXPECT_EQ(values[i].get<std::string>(), d.name);
        EXPECT_EQ(listed.at(d.name).get<int>(), d.size) << d.name;
    }
}

TEST(Config, MarkerIdBeyondItsDictionaryIsRefused) {
    const std::string text = R"([camera]
source = "file:/tmp/x.mkv"
focal_px = 600

[[object]]
name = "tag"
method = "marker"
marker_dictionary = "apriltag_36h11"
size_m = 0.15
marker_id = 587
)";
    const auto r = load_config_text(text, "m.toml");
    EXPECT_TRUE(has_problem(r, "object.tag.marker_id", 10,
                            "expected 0 to 586 (dictionary apriltag_36h11 has 587 markers), found 587"));
    const auto ok = load_config_text(text.substr(0, text.rfind("587")) + "586\n", "m.toml");
    EXPECT_FALSE(has_problem(ok, "object.tag.marker_id"));
    ASSERT_EQ(ok.config.objects.size(), 1u);
    EXPECT_EQ(ok.config.objects[0].method, DetectMethod::Marker);
    EXPECT_EQ(ok.config.objects[0].marker_id, 586);
}
