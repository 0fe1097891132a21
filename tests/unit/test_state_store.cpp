// The [state] folder: counts and settings survive a restart, a save never leaves a half-written file, and a
// damaged file costs its contents (reported), never the daemon.
#include <gtest/gtest.h>

#include <cmath>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "app/state_store.hpp"
#include "vision/motion_counter.hpp"

using namespace ranged;
namespace fs = std::filesystem;

namespace {

void write_text(const fs::path& path, const std::string& text) {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out << text;
    ASSERT_TRUE(out.good()) << path;
}

std::string read_text(const fs::path& path) {
    std::ifstream in(path, std::ios::binary);
    std::ostringstream ss;
    ss << in.rdbuf();
    return ss.str();
}

std::vector<std::string> names_in(const fs::path& folder) {
    std::vector<std::string> out;
    for (const auto& e : fs::directory_iterator(folder)) out.push_back(e.path().filename().string());
    std::sort(out.begin(), out.end());
    return out;
}

// Each test gets a fresh folder of its own, so no test sees another's files.
class StateStoreTest : public ::testing::Test {
protected:
    void SetUp() override {
        std::string tmpl = ::testing::TempDir() + "ranged_state_XXXXXX";
        ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
        root_ = tmpl;
    }
    void TearDown() override {
        std::error_code ec;
        fs::remove_all(root_, ec);
    }

    // Loads counts.json holding `text`; the error string is returned through `error`.
    std::vector<LineReport> load_counts_from(const std::string& text, std::string& error) const {
        write_text(root_ / "counts.json", text);
        return StateStore(root_.string()).load_counts(error);
    }
    std::vector<ZoneSetting> load_settings_from(const std::string& text, std::string& error) const {
        write_text(root_ / "settings.json", text);
        return StateStore(root_.string()).load_settings(error);
    }

    fs::path root_;
};

}  // namespace

TEST_F(StateStoreTest, AnEmptyFolderNameDisablesTheStore) {
    StateStore store("");
    EXPECT_FALSE(store.enabled());
    std::string error;
    EXPECT_TRUE(store.load_counts(error).empty());
    EXPECT_TRUE(store.load_settings(error).empty());
    EXPECT_EQ(error, "");
    EXPECT_TRUE(StateStore(root_.string()).enabled());
}

TEST_F(StateStoreTest, NoFilesYetIsNoStateAndNoError) {
    // The first start of a new appliance: nothing saved, nothing to complain about.
    StateStore store(root_.string());
    std::string error;
    EXPECT_TRUE(store.load_counts(error).empty());
    EXPECT_TRUE(store.load_settings(error).empty());
    EXPECT_EQ(error, "");
}

TEST_F(StateStoreTest, CountsRoundTrip) {
    StateStore store(root_.string());
    // The largest count the register holds must survive, as must the order of the lines.
    const std::vector<LineReport> saved = {{"door", 12, 7}, {"gate", 0, 0}, {"dock", 4294967295u, 1}};
    std::string error;
    ASSERT_TRUE(store.save_counts(saved, error)) << error;
    const auto loaded = store.load_counts(error);
    EXPECT_EQ(error, "");
    ASSERT_EQ(loaded.size(), saved.size());
    for (size_t k = 0; k < saved.size(); ++k) {
        EXPECT_EQ(loaded[k].name, saved[k].name);
        EXPECT_EQ(loaded[k].in, saved[k].in);
        EXPECT_EQ(loaded[k].out, saved[k].out);
    }
}

TEST_F(StateStoreTest, SettingsRoundTripExactly) {
    StateStore store(root_.string());
    // Values a Modbus write produces (millimetres as metres) and one with no short decimal form: a restart
    // must apply exactly the threshold that was written, not a rounded one.
    const std::vector<ZoneSetting> saved = {{"stop", 0.8, 0.05}, {"warn", 1.0 / 3.0, 0.001}};
    std::string error;
    ASSERT_TRUE(store.save_settings(saved, error)) << error;
    const auto loaded = store.load_settings(error);
    EXPECT_EQ(error, "");
    ASSERT_EQ(loaded.size(), saved.size());
    for (size_t k = 0; k < saved.size(); ++k) {
        EXPECT_EQ(loaded[k].name, saved[k].name);
        EXPECT_EQ(loaded[k].distance_m, saved[k].distance_m);
        EXPECT_EQ(loaded[k].hysteresis_m, saved[k].hysteresis_m);
    }
}

TEST_F(StateStoreTest, CountsAndSettingsAreSeparateFiles) {
    StateStore store(root_.string());
    std::string error;
    ASSERT_TRUE(store.save_counts({{"door", 1, 2}}, error)) << error;
    ASSERT_TRUE(store.save_settings({{"stop", 0.5, 0.02}}, error)) << error;
    ASSERT_TRUE(store.save_counts({{"door", 3, 4}}, error)) << error;  // must not touch the settings
    EXPECT_EQ(store.load_settings(error).at(0).distance_m, 0.5);
    EXPECT_EQ(store.load_counts(error).at(0).in, 3u);
    EXPECT_EQ(error, "");
}

TEST_F(StateStoreTest, SaveLeavesNoTemporaryFile) {
    StateStore store(root_.string());
    std::string error;
    for (uint32_t i = 0; i < 3; ++i) {
        ASSERT_TRUE(store.save_counts({{"door", i, i}}, error)) << error;
        ASSERT_TRUE(store.save_settings({{"stop", 0.1 * i, 0.01}}, error)) << error;
    }
    EXPECT_EQ(names_in(root_), (std::vector<std::string>{"counts.json", "settings.json"}));
}

TEST_F(StateStoreTest, SaveReplacesTheFileWholeByRename) {
    StateStore store(root_.string());
    std::string error;
    // A long file first, so a write in place that did not truncate would leave its tail behind.
    std::vector<LineReport> many;
    for (uint32_t i = 0; i < 50; ++i) many.push_back({"line" + std::to_string(i), i, 1000 + i});
    ASSERT_TRUE(store.save_counts(many, error)) << error;
    const std::string before = read_text(root_ / "counts.json");

    // A reader that has the old file open (the daemon's own load at start, a backup tool) must go on
    // seeing the old contents whole: only a new file renamed over the old one gives that.
    std::ifstream old_reader(root_ / "counts.json", std::ios::binary);
    ASSERT_TRUE(old_reader.is_open());

    ASSERT_TRUE(store.save_counts({{"door", 5, 6}}, error)) << error;

    std::ostringstream old_contents;
    old_contents << old_reader.rdbuf();
    EXPECT_EQ(old_contents.str(), before);

    const auto loaded = store.load_counts(error);
    EXPECT_EQ(error, "");
    ASSERT_EQ(loaded.size(), 1u);
    EXPECT_EQ(loaded[0].name, "door");
    EXPECT_EQ(loaded[0].in, 5u);
    EXPECT_EQ(loaded[0].out, 6u);
}

TEST_F(StateStoreTest, AStaleTemporaryFileFromAPowerCutIsIgnoredAndCleanedUp) {
    // A power cut between writing the temporary file and the rename leaves counts.json.tmp next to the
    // last good counts.json: the good file is what loads, and the next save gets rid of the leftover.
    StateStore store(root_.string());
    std::string error;
    ASSERT_TRUE(store.save_counts({{"door", 9, 8}}, error)) << error;
    write_text(root_ / "counts.json.tmp", "{\"lines\": [{\"name\": \"door\", \"in\": 1");
    const auto loaded = store.load_counts(error);
    EXPECT_EQ(error, "");
    ASSERT_EQ(loaded.size(), 1u);
    EXPECT_EQ(loaded[0].in, 9u);

    ASSERT_TRUE(store.save_counts({{"door", 10, 8}}, error)) << error;
    EXPECT_EQ(names_in(root_), (std::vector<std::string>{"counts.json"}));
    EXPECT_EQ(store.load_counts(error).at(0).in, 10u);
}

TEST_F(StateStoreTest, SaveIntoAMissingFolderFailsWithTheReason) {
    StateStore store((root_ / "gone").string());
    std::string error;
    EXPECT_FALSE(store.save_counts({{"door", 1, 1}}, error));
    EXPECT_NE(error.find("counts.json"), std::string::npos) << error;
    EXPECT_NE(error.find("No such file or directory"), std::string::npos) << error;
    error.clear();
    EXPECT_FALSE(store.save_settings({{"stop", 1, 0.1}}, error));
    EXPECT_NE(error.find("settings.json"), std::string::npos) << error;
}

TEST_F(StateStoreTest, SaveOverADirectoryFailsWithTheReason) {
    // The rename itself fails (counts.json is a folder that is not empty): reported, not taken as saved.
    fs::create_directories(root_ / "counts.json" / "inside");
    StateStore store(root_.string());
    std::string error;
    EXPECT_FALSE(store.save_counts({{"door", 1, 1}}, error));
    EXPECT_NE(error.find("counts.json"), std::string::npos) << error;
    EXPECT_TRUE(fs::is_directory(root_ / "counts.json"));
}

TEST_F(StateStoreTest, DamagedCountsAreReportedAndStartAtZero) {
    const std::vector<std::pair<std::string, std::string>> cases = {
        {"empty", ""},
        {"truncated", "{\"lines\": [{\"name\": \"door\", \"in\": 3, \"ou"},
        {"not an object", "[1, 2, 3]"},
        {"a bare number", "42"},
        {"no lines", "{\"zones\": []}"},
        {"lines not a list", "{\"lines\": 5}"},
        {"count as a string", "{\"lines\": [{\"name\": \"door\", \"in\": \"3\", \"out\": 0}]}"},
        {"count null", "{\"lines\": [{\"name\": \"door\", \"in\": null, \"out\": 0}]}"},
        {"name as a number", "{\"lines\": [{\"name\": 7, \"in\": 3, \"out\": 0}]}"},
        {"missing out", "{\"lines\": [{\"name\": \"door\", \"in\": 3}]}"},
        {"trailing garbage", "{\"lines\": []} x"},
        {"binary", std::string("\x00\xff\xfe{", 4)},
    };
    for (const auto& [what, text] : cases) {
        SCOPED_TRACE(what);
        std::string error;
        const auto loaded = load_counts_from(text, error);
        EXPECT_TRUE(loaded.empty());
        EXPECT_NE(error.find("counts.json: damaged"), std::string::npos) << error;
    }
}

TEST_F(StateStoreTest, OneBadEntryDiscardsTheWholeCountsFile) {
    // Half a restore would be worse than none: the counts of the good line would not match the bad one's.
    std::string error;
    const auto loaded = load_counts_from(
        "{\"lines\": [{\"name\": \"door\", \"in\": 3, \"out\": 4}, {\"name\": \"gate\", \"in\": \"x\", \"out\": 0}]}",
        error);
    EXPECT_TRUE(loaded.empty());
    EXPECT_NE(error.find("damaged"), std::string::npos) << error;
}

TEST_F(StateStoreTest, DamagedSettingsAreReportedAndTheConfigApplies) {
    const std::vector<std::pair<std::string, std::string>> cases = {
        {"empty", ""},
        {"truncated", "{\"zones\": [{\"name\": \"stop\", \"distance_m\": 0."},
        {"not an object", "\"stop\""},
        {"no zones", "{\"lines\": []}"},
        {"distance as a string", "{\"zones\": [{\"name\": \"stop\", \"distance_m\": \"0.8\", \"hysteresis_m\": 0.1}]}"},
        {"missing hysteresis", "{\"zones\": [{\"name\": \"stop\", \"distance_m\": 0.8}]}"},
        {"entry not an object", "{\"zones\": [0.8]}"},
    };
    for (const auto& [what, text] : cases) {
        SCOPED_TRACE(what);
        std::string error;
        const auto loaded = load_settings_from(text, error);
        EXPECT_TRUE(loaded.empty());
        EXPECT_NE(error.find("settings.json: damaged, the config's values apply"), std::string::npos) << error;
    }
}

TEST_F(StateStoreTest, ADamagedFileDoesNotSpoilTheOther) {
    StateStore store(root_.string());
    std::string error;
    ASSERT_TRUE(store.save_settings({{"stop", 0.7, 0.05}}, error)) << error;
    write_text(root_ / "counts.json", "{\"lines\": [");
    EXPECT_TRUE(store.load_counts(error).empty());
    EXPECT_FALSE(error.empty());
    error.clear();
    const auto settings = store.load_settings(error);
    EXPECT_EQ(error, "");
    ASSERT_EQ(settings.size(), 1u);
    EXPECT_EQ(settings[0].distance_m, 0.7);
}

TEST_F(StateStoreTest, UnknownKeysAreIgnored) {
    // A file written by a newer release may carry more than this one reads; what it does read still loads.
    std::string error;
    const auto counts = load_counts_from(
        "{\"version\": 2, \"lines\": [{\"name\": \"door\", \"in\": 1, \"out\": 2, \"since\": \"2024-01-01\"}]}", error);
    EXPECT_EQ(error, "");
    ASSERT_EQ(counts.size(), 1u);
    EXPECT_EQ(counts[0].in, 1u);
    EXPECT_EQ(counts[0].out, 2u);
}

TEST_F(StateStoreTest, EntriesForNamesNotInTheConfigAreIgnoredWhenRestored) {
    // The store knows no config: it returns every saved entry by name, and matching them to the config is
    // the consumer's. For counts that is MotionCounter::set_counts, which the daemon feeds the loaded list.
    StateStore store(root_.string());
    std::string error;
    ASSERT_TRUE(store.save_counts({{"removed", 50, 60}, {"door", 3, 4}}, error)) << error;
    const auto loaded = store.load_counts(error);
    EXPECT_EQ(error, "");
    ASSERT_EQ(loaded.size(), 2u);
    EXPECT_EQ(loaded[0].name, "removed");

    LineConfig door{"door", {100, 0}, {100, 200}, 4};
    LineConfig gate{"gate", {0, 100}, {200, 100}, 4};
    MotionCounter counter({door, gate});
    counter.set_counts(loaded);
    const auto counts = counter.counts();
    ASSERT_EQ(counts.size(), 2u);  // no line appears for "removed"
    EXPECT_EQ(counts[0].name, "door");
    EXPECT_EQ(counts[0].in, 3u);
    EXPECT_EQ(counts[0].out, 4u);
    EXPECT_EQ(counts[1].name, "gate");  // not in the file: stays at zero
    EXPECT_EQ(counts[1].in, 0u);
    EXPECT_EQ(counts[1].out, 0u);
}

TEST_F(StateStoreTest, SettingsForZonesNotInTheConfigAreReturnedForTheCallerToSkip) {
    // Settings are matched to the config's zones by the frame loop, by name: the store must hand back each
    // entry with its own name intact (and never invent one), in the file's order.
    StateStore store(root_.string());
    std::string error;
    ASSERT_TRUE(store.save_settings({{"old_zone", 2.0, 0.2}, {"stop", 0.6, 0.05}}, error)) << error;
    const auto loaded = store.load_settings(error);
    EXPECT_EQ(error, "");
    ASSERT_EQ(loaded.size(), 2u);
    EXPECT_EQ(loaded[0].name, "old_zone");
    EXPECT_EQ(loaded[1].name, "stop");
    EXPECT_EQ(loaded[1].distance_m, 0.6);
}

TEST_F(StateStoreTest, PrepareCreatesTheFolderAndItsParents) {
    const fs::path folder = root_ / "var" / "lib" / "ranged";
    StateStore store(folder.string());
    std::string error;
    ASSERT_TRUE(store.prepare(error)) << error;
    EXPECT_TRUE(fs::is_directory(folder));
    EXPECT_TRUE(store.prepare(error)) << error;  // a second start: the folder is there already
    EXPECT_EQ(error, "");
    // And the prepared folder is usable at once.
    EXPECT_TRUE(store.save_counts({{"door", 1, 1}}, error)) << error;
}

TEST_F(StateStoreTest, PrepareRefusesAPathThatIsAFile) {
    write_text(root_ / "state", "not a folder");
    StateStore store((root_ / "state").string());
    std::string error;
    EXPECT_FALSE(store.prepare(error));
    EXPECT_NE(error.find((root_ / "state").string() + ": cannot create the state folder"), std::string::npos)
        << error;
    EXPECT_NE(error.find("Not a directory"), std::string::npos) << error;
    EXPECT_EQ(read_text(root_ / "state"), "not a folder");  // and leaves the file alone
}

TEST_F(StateStoreTest, PrepareReportsAFolderThatCannotBeCreated) {
    // A file where a parent folder should be: a read-only parent would not stop the tests when run as root.
    write_text(root_ / "parent", "");
    const fs::path folder = root_ / "parent" / "state";
    StateStore store(folder.string());
    std::string error;
    EXPECT_FALSE(store.prepare(error));
    EXPECT_NE(error.find(folder.string() + ": cannot create the state folder"), std::string::npos) << error;
}

// Restored values obey the rules a Modbus write obeys: a count that would wrap, a zone distance of 0 or 1e300,
// a NaN; each refuses the whole file with the reason, never a wrapped or zeroed value.
TEST_F(StateStoreTest, OutOfRangeCountsAreRefusedNotWrapped) {
    for (const char* bad : {"-1", "4294967296", "1e20", "3.7", "true"}) {
        std::string err;
        EXPECT_TRUE(load_counts_from(std::string(R"({"lines":[{"name":"door","in":)") + bad + R"(,"out":0}]})", err)
                        .empty())
            << bad;
        EXPECT_NE(err.find("counts.json"), std::string::npos) << bad << ": " << err;
        EXPECT_NE(err.find("not a count"), std::string::npos) << bad << ": " << err;
    }
    std::string err;
    ASSERT_EQ(load_counts_from(R"({"lines":[{"name":"door","in":4294967295,"out":0}]})", err).size(), 1u) << err;
}

TEST_F(StateStoreTest, SavedZoneSettingsOutsideTheWriteRulesAreRefused) {
    for (const char* bad : {R"("distance_m":0,"hysteresis_m":0)", R"("distance_m":-1,"hysteresis_m":0)",
                            R"("distance_m":1e300,"hysteresis_m":0)", R"("distance_m":0.8,"hysteresis_m":6)"}) {
        std::string err;
        EXPECT_TRUE(load_settings_from(std::string(R"({"zones":[{"name":"stop",)") + bad + "}]}", err).empty()) << bad;
        EXPECT_NE(err.find("zone stop"), std::string::npos) << bad << ": " << err;
    }
    EXPECT_TRUE(zone_setting_problem({"z", std::nan(""), 0}).has_value());
    EXPECT_FALSE(zone_setting_problem({"z", 0.8, 0.05}).has_value());
}

TEST_F(StateStoreTest, AFileThatIsThereButUnreadableIsAnErrorNotNoState) {
    // A symlink loop: before, this read as "no state yet", and the counts restarted at zero over it.
    std::filesystem::create_symlink(root_ / "counts.json", root_ / "counts.json");
    std::string err;
    EXPECT_TRUE(StateStore(root_.string()).load_counts(err).empty());
    EXPECT_NE(err.find("counts.json: cannot read"), std::string::npos) << err;
    std::string kept;
    ASSERT_TRUE(StateStore(root_.string()).keep_aside("counts.json", kept));
    EXPECT_TRUE(std::filesystem::is_symlink(kept));
    err.clear();
    EXPECT_TRUE(StateStore(root_.string()).load_counts(err).empty());
    EXPECT_TRUE(err.empty()) << err;
}

// Regions, lines and classes drawn and taught on the web page go through the same file: kept whole over a
// restart, and a file holding one the write rules refuse is refused whole.
TEST_F(StateStoreTest, RegionsLinesAndTaughtClassesRoundTripAndAreCheckedOnLoad) {
    StateStore store(root_.string());
    Overrides o;
    ZoneSetting z{"stop", 0.8, 0.05};
    z.region_px = {{0, 0}, {80, 0}, {80, 60}, {0, 60}};
    z.config_region_px = std::vector<PointPx>{};
    z.origin = "http (127.0.0.1)";
    o.zones.push_back(z);
    o.lines.push_back({"door", {320, 0}, {320, 480}, "http (127.0.0.1)", "2026-12-22T03:00:00Z",
                       std::make_pair(PointPx{0, 240}, PointPx{640, 240})});
    ClassSetting c;
    c.name = "taught";
    c.hsv_min = {172, 133, 45};
    c.hsv_max = {8, 255, 255};
    c.size_m = 0.2;
    c.other_size_m = 0.1;
    c.shape = ObjectShape::Rectangle;
    ObjectClass was;
    was.name = "taught";
    was.method = DetectMethod::Difference;
    was.size_m = 0.3;
    c.config_class = was;
    o.classes.push_back(c);
    std::string error;
    ASSERT_TRUE(store.save_overrides(o, error)) << error;
    const Overrides back = store.load_overrides(error);
    ASSERT_TRUE(error.empty()) << error;
    ASSERT_EQ(back.zones.size(), 1u);
    EXPECT_EQ(back.zones[0].region_px, z.region_px);
    ASSERT_TRUE(back.zones[0].config_region_px.has_value());
    EXPECT_TRUE(back.zones[0].config_region_px->empty());
    ASSERT_EQ(back.lines.size(), 1u);
    EXPECT_EQ(back.lines[0].to_px, (PointPx{320, 480}));
    EXPECT_EQ(back.lines[0].config_px->first, (PointPx{0, 240}));
    ASSERT_EQ(back.classes.size(), 1u);
    EXPECT_EQ(back.classes[0].hsv_min, c.hsv_min);
    EXPECT_EQ(back.classes[0].shape, ObjectShape::Rectangle);
    ASSERT_TRUE(back.classes[0].config_class.has_value());
    EXPECT_TRUE(same_taught_keys(*back.classes[0].config_class, was));

    const std::pair<const char*, const char*> refused[] = {
        {"a region of two points", R"({"zones": [{"name": "stop", "distance_m": 0.8, "hysteresis_m": 0.05,
            "region_px": [[0, 0], [9, 9]]}]})"},
        {"a line of no length", R"({"zones": [], "lines": [{"name": "door", "from_px": [5, 5], "to_px": [5, 6]}]})"},
        {"a point that is not one", R"({"zones": [], "lines": [{"name": "door", "from_px": [5], "to_px": [50, 6]}]})"},
        {"a hue past 179", R"({"zones": [], "objects": [{"name": "t", "hsv_min": [0, 0, 0], "hsv_max": [180, 255, 255],
            "size_m": 0.2}]})"},
        {"a size of zero", R"({"zones": [], "objects": [{"name": "t", "hsv_min": [0, 0, 0], "hsv_max": [10, 255, 255],
            "size_m": 0}]})"},
        {"an unknown shape", R"({"zones": [], "objects": [{"name": "t", "hsv_min": [0, 0, 0], "hsv_max": [10, 255, 255],
            "size_m": 0.2, "shape": "star"}]})"},
    };
    for (const auto& [what, text] : refused) {
        SCOPED_TRACE(what);
        write_text(root_ / "settings.json", text);
        std::string err;
        EXPECT_TRUE(store.load_overrides(err).empty());
        EXPECT_NE(err.find("settings.json: damaged, the config's values apply"), std::string::npos) << err;
    }
}

TEST(WriteRules, RegionsLinesAndClassesSayWhatIsWrong) {
    EXPECT_NE(region_problem({{0, 0}, {10, 0}}, 640, 480)->find("3 to 64 points, found 2"), std::string::npos);
    EXPECT_NE(region_problem({{0, 0}, {641, 0}, {0, 10}}, 640, 480)->find("[641, 0] lies outside the 640x480 image"),
              std::string::npos);
    EXPECT_NE(region_problem({{0, 0}, {5, 5}, {10, 10}}, 640, 480)->find("encloses 0 px"), std::string::npos);
    EXPECT_FALSE(region_problem({{0, 0}, {640, 0}, {640, 480}}, 640, 480));
    EXPECT_NE(line_problem({0, 0}, {2, 2}, 640, 480)->find("under 4 px apart"), std::string::npos);
    EXPECT_NE(line_problem({0, 0}, {NAN, 2}, 640, 480)->find("to_px"), std::string::npos);
    ClassSetting c;
    c.name = "box";
    c.size_m = 0.2;
    EXPECT_FALSE(class_setting_problem(c));
    c.hsv_min = {170, 100, 50};
    c.hsv_max = {10, 255, 255};  // a hue range through red
    EXPECT_FALSE(class_setting_problem(c));
    c.hsv_min[1] = 200, c.hsv_max[1] = 100;
    EXPECT_NE(class_setting_problem(c)->find("S min 200 is above max 100"), std::string::npos);
    c.hsv_min[1] = 0;
    c.name = "a b";
    EXPECT_NE(class_setting_problem(c)->find("name:"), std::string::npos);
}

TEST(WriteRules, CameraSettingsBecomeTheUrisOptions) {
    CameraSetting c;
    EXPECT_NE(camera_setting_problem(c)->find("expected exposure_us and/or gain"), std::string::npos);
    c.exposure_us = 8000;
    EXPECT_FALSE(camera_setting_problem(c));
    EXPECT_EQ(uri_with_camera_setting("v4l2:/dev/video0", c), "v4l2:/dev/video0?exposure_us=8000");
    c.gain = 2.5;
    EXPECT_EQ(uri_with_camera_setting("v4l2:/dev/video0?width=640&gain=16&exposure_us=100", c),
              "v4l2:/dev/video0?width=640&exposure_us=8000&gain=2.5");
    CameraSetting only_gain;
    only_gain.gain = 16;
    EXPECT_EQ(uri_with_camera_setting("libcamera:0?exposure_us=100", only_gain), "libcamera:0?exposure_us=100&gain=16");
    only_gain.gain = 1000000;  // whole, never 1e+06 (V4L2's gain option takes whole numbers only)
    EXPECT_EQ(uri_with_camera_setting("v4l2:/dev/video0", only_gain), "v4l2:/dev/video0?gain=1000000");
    c.exposure_us = 0;
    EXPECT_NE(camera_setting_problem(c)->find("exposure_us 0 is outside"), std::string::npos);
}

TEST_F(StateStoreTest, TheCamerasExposureAndGainAreKept) {
    StateStore store(root_.string());
    Overrides o;
    CameraSetting c;
    c.gain = 77;
    c.origin = "http (127.0.0.1)";
    o.camera = c;
    std::string error;
    ASSERT_TRUE(store.save_overrides(o, error)) << error;
    const auto back = store.load_overrides(error);
    ASSERT_TRUE(error.empty()) << error;
    ASSERT_TRUE(back.camera.has_value());
    EXPECT_EQ(back.camera->gain, 77);
    EXPECT_FALSE(back.camera->exposure_us.has_value());
    write_text(root_ / "settings.json", R"({"zones": [], "camera": {"exposure_us": -5}})");
    EXPECT_TRUE(store.load_overrides(error).empty());
    EXPECT_NE(error.find("camera: exposure_us: expected a whole number from 0 to 100000000, found -5"), std::string::npos)
        << error;
    // Numbers past int are refused, never wrapped into range.
    for (const char* text : {R"({"zones": [], "camera": {"exposure_us": 4294967297}})",
                             R"({"zones": [], "camera": {"exposure_us": 1e10}})",
                             R"({"zones": [], "objects": [{"name": "t", "hsv_min": [4294967296, 0, 0], "hsv_max": [10, 255, 255], "size_m": 0.2}]})"}) {
        SCOPED_TRACE(text);
        write_text(root_ / "settings.json", text);
        std::string err;
        EXPECT_TRUE(store.load_overrides(err).empty());
        EXPECT_NE(err.find("expected a whole number"), std::string::npos) << err;
    }
}
