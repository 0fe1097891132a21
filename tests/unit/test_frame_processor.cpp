// The frame processor's fault policy, driven with synthetic frames: nothing is "all well" before the first
// good frame; stale, lost, overrun, no calibration (mono and stereo), a failed output and a frame that does
// not fit the calibration all de-energize the outputs; commands apply at a frame boundary.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "app/frame_processor.hpp"
#include "app/state_store.hpp"
#include "config/config.hpp"
#include "io/sink.hpp"
#include "vision/ranging.hpp"
#include "demo_config.hpp"

using namespace ranged;

namespace {

constexpr FaultBits bit(Fault f) { return fault_bit(f); }

// A sink that keeps what it is given, as the daemon's outputs would receive it.
class RecordingSink : public Sink {
public:
    std::string name() const override { return "recording"; }
    void publish(const Report& r) override {
        reports.push_back(r);
        ++stats_.written;
    }
    void publish_idle(const Report& r) override { idle.push_back(r); }
    SinkStats stats() const override { return stats_; }
    std::vector<Report> reports, idle;

private:
    SinkStats stats_;
};

Config config_from(const std::string& toml) {
    LoadResult r = load_config_text(toml, "test.toml");
    for (const auto& p : r.problems) ADD_FAILURE() << p.format();
    return r.config;
}

// 0.20 m red box, f = 600 px: a box `width_px` wide is at 120 / width_px metres.
const std::string kMono = unit::demo_mono_config("file:/nonexistent.mkv");

// A grey scene with sensor noise (identical frames are fault image_frozen) and, optionally, a red box.
Frame scene(int64_t index, cv::Size size, int box_width_px = 0) {
    Frame f;
    f.index = index;
    f.time_s = static_cast<double>(index) / 30.0;
    f.arrival_ns = monotonic_ns();
    f.image = cv::Mat(size, CV_8UC3, cv::Scalar(110, 110, 110));
    cv::Mat noise(size, CV_8UC3);
    cv::theRNG().state = static_cast<uint64_t>(index) + 1;
    cv::randu(noise, cv::Scalar::all(0), cv::Scalar::all(8));
    f.image += noise;
    if (box_width_px > 0) {
        const cv::Point c(size.width / 2, size.height / 2);
        cv::rectangle(f.image, cv::Rect(c.x - box_width_px / 2, c.y - box_width_px / 2, box_width_px, box_width_px),
                      cv::Scalar(20, 20, 200), cv::FILLED);
    }
    return f;
}

struct Rig {
    explicit Rig(const std::string& toml, std::optional<double> budget_ms = std::nullopt, const std::string& state = "")
        : config(config_from(toml)), control(settings(config)), store(state) {
        processor = std::make_unique<FrameProcessor>(config, make_ranging(config), control, store, budget_ms);
    }
    static std::vector<ZoneSetting> settings(const Config& c) {
        std::vector<ZoneSetting> out;
        for (const auto& z : c.zones) out.push_back({z.name, z.distance_m, z.hysteresis_m});
        return out;
    }
    Report run(const Frame& f, FrameContext ctx = {}) {
        Report r = processor->process(f, ctx);
        sink.publish(r);
        processor->account(0.1);
        return r;
    }
    Config config;
    ControlState control;
    StateStore store;
    std::unique_ptr<FrameProcessor> processor;
    RecordingSink sink;
};

}  // namespace

TEST(FrameProcessor, OutputsStayOffUntilTheFirstGoodFrame) {
    Rig rig(kMono);
    const cv::Size size(320, 240);
    // A dark frame first: a fault, so nothing is energized.
    Frame dark = scene(0, size);
    dark.image.setTo(cv::Scalar(2, 2, 2));
    Report r = rig.run(dark);
    EXPECT_TRUE(r.faults & bit(Fault::ImageDark));
    ASSERT_EQ(r.zones.size(), 1u);
    EXPECT_FALSE(r.zones[0].output_on);
    // The first good frame with nothing in the zone: all well, energized.
    r = rig.run(scene(1, size));
    EXPECT_EQ(r.faults, 0u);
    EXPECT_TRUE(r.zones[0].output_on);
    EXPECT_EQ(r.frames_processed, 2u);
    EXPECT_EQ(rig.sink.reports.size(), 2u);
}

TEST(FrameProcessor, AnObjectInTheZoneDeEnergizesItsOutput) {
    Rig rig(kMono);
    const cv::Size size(320, 240);
    rig.run(scene(0, size));
    Report r;
    // 120 px wide: 1.0 m, outside the 0.8 m zone; then 200 px: 0.6 m, inside.
    for (int i = 1; i < 4; ++i) r = rig.run(scene(i, size, 120));
    ASSERT_TRUE(r.nearest_m.has_value());
    EXPECT_NEAR(*r.nearest_m, 1.0, 0.05);
    EXPECT_TRUE(r.zones[0].output_on);
    for (int i = 4; i < 12; ++i) r = rig.run(scene(i, size, 200));
    ASSERT_TRUE(r.nearest_m.has_value());
    EXPECT_NEAR(*r.nearest_m, 0.6, 0.05);
    EXPECT_TRUE(r.zones[0].alarm);
    EXPECT_FALSE(r.zones[0].output_on);
}

TEST(FrameProcessor, StaleAndLostAreFaultsWithEveryOutputOff) {
    Rig rig(kMono);
    const Report good = rig.run(scene(0, {320, 240}));
    ASSERT_TRUE(good.zones[0].output_on);
    const Report stale = rig.processor->idle(true, false, {});
    EXPECT_FALSE(stale.has_frame);
    EXPECT_TRUE(stale.faults & bit(Fault::StaleFrames));
    EXPECT_FALSE(stale.zones[0].output_on);
    const Report lost = rig.processor->idle(false, true, {});
    EXPECT_TRUE(lost.faults & bit(Fault::CameraLost));
    EXPECT_FALSE(lost.faults & bit(Fault::StaleFrames));
    EXPECT_FALSE(lost.zones[0].output_on);
    // Frames return: the faults clear with the next good frame.
    const Report back = rig.run(scene(1, {320, 240}));
    EXPECT_EQ(back.faults, 0u);
    EXPECT_TRUE(back.zones[0].output_on);
}

TEST(FrameProcessor, OverrunRaisedAfterOverrunFramesInARowAndClearedByOneInBudget) {
    Rig rig(kMono, 10.0);
    const cv::Size size(320, 240);
    const int n = rig.config.faults.overrun_frames;
    int64_t i = 0;
    for (; i < n; ++i) {
        const Report r = rig.processor->process(scene(i, size), {});
        EXPECT_FALSE(r.faults & bit(Fault::ProcessingOverrun)) << "frame " << i;
        rig.processor->account(25.0);  // over the 10 ms budget
    }
    Report r = rig.processor->process(scene(i++, size), {});
    EXPECT_TRUE(r.faults & bit(Fault::ProcessingOverrun));
    EXPECT_FALSE(r.zones[0].output_on);
    rig.processor->account(1.0);
    r = rig.processor->process(scene(i++, size), {});
    EXPECT_FALSE(r.faults & bit(Fault::ProcessingOverrun));
}

TEST(FrameProcessor, NoOverrunForARecordingWithoutABudget) {
    Rig rig(kMono);
    for (int64_t i = 0; i < 10; ++i) {
        const Report r = rig.processor->process(scene(i, {320, 240}), {});
        EXPECT_FALSE(r.faults & bit(Fault::ProcessingOverrun));
        rig.processor->account(1000.0);
    }
}

TEST(FrameProcessor, AFailedOutputIsAFault) {
    Rig rig(kMono);
    rig.run(scene(0, {320, 240}));
    FrameContext ctx;
    ctx.sink_failed = true;
    ctx.dropped_frames = 7;
    const Report r = rig.run(scene(1, {320, 240}), ctx);
    EXPECT_TRUE(r.faults & bit(Fault::SinkFailed));
    EXPECT_FALSE(r.zones[0].output_on);
    EXPECT_EQ(r.dropped_frames, 7u);
}

TEST(FrameProcessor, MonoWithoutCalibrationIsFaultNoCalibration) {
    std::string toml = kMono;
    // A calibration file that is not there (the config check reports it; the daemon runs with the fault).
    toml.replace(toml.find("focal_px = 600.0"), 16, "calibration = \"/nonexistent/mono.yaml\"");
    Rig rig(toml);
    const Report r = rig.run(scene(0, {320, 240}, 120));
    EXPECT_TRUE(r.faults & bit(Fault::NoCalibration));
    EXPECT_FALSE(r.calibration_loaded);
    EXPECT_FALSE(r.zones[0].output_on);
    EXPECT_FALSE(rig.processor->ranging().calibration_problem().empty());
}

TEST(FrameProcessor, MonoFocalOnlyCalibrationIsLoaded) {
    Rig rig(kMono);
    const Report r = rig.run(scene(0, {320, 240}));
    EXPECT_TRUE(r.calibration_loaded);
    EXPECT_FALSE(r.faults & bit(Fault::NoCalibration));
    EXPECT_STREQ(rig.processor->ranging().kind(), "mono");
}

TEST(FrameProcessor, AMonoFrameOfAnotherSizeIsCorruptNeverADistance) {
    Rig rig(kMono);
    Report r = rig.run(scene(0, {320, 240}, 120));
    r = rig.run(scene(1, {320, 240}, 120));
    ASSERT_TRUE(r.nearest_m.has_value());
    // A half-size frame measured with the 320x240 calibration would read twice the distance.
    r = rig.run(scene(2, {160, 120}, 60));
    EXPECT_TRUE(r.faults & bit(Fault::CorruptFrame));
    EXPECT_FALSE(r.nearest_m.has_value());
    EXPECT_TRUE(r.objects.empty());
    EXPECT_FALSE(r.zones[0].output_on);
    // Back to the calibrated size: measured again.
    r = rig.run(scene(3, {320, 240}, 120));
    EXPECT_FALSE(r.faults & bit(Fault::CorruptFrame));
    ASSERT_TRUE(r.nearest_m.has_value());
    EXPECT_NEAR(*r.nearest_m, 1.0, 0.05);
}

namespace {

// A stereo calibration of two ideal cameras (f = 700 px, baseline 6 cm), as rangecfg calibrate writes it.
std::string write_stereo_calibration(const std::string& path, cv::Size size) {
    const cv::Mat M = (cv::Mat_<double>(3, 3) << 700, 0, size.width / 2.0, 0, 700, size.height / 2.0, 0, 0, 1);
    const cv::Mat D = cv::Mat::zeros(1, 5, CV_64F), R = cv::Mat::eye(3, 3, CV_64F);
    const cv::Mat T = (cv::Mat_<double>(3, 1) << -0.06, 0, 0);
    cv::Mat R1, R2, P1, P2, Q;
    cv::stereoRectify(M, D, M, D, size, R, T, R1, R2, P1, P2, Q, cv::CALIB_ZERO_DISPARITY, 0);
    cv::FileStorage fs(path, cv::FileStorage::WRITE);
    fs << "image_width" << size.width << "image_height" << size.height << "M1" << M << "D1" << D << "M2" << M
       << "D2" << D << "R" << R << "T" << T << "R1" << R1 << "R2" << R2 << "P1" << P1 << "P2" << P2 << "Q" << Q
       << "rms" << 0.1;
    return path;
}

std::string stereo_toml(const std::string& calibration) {
    return "[stereo]\nsource = \"sbs:file:/nonexistent.mkv\"\ncalibration = \"" + calibration +
           "\"\nnum_disparities = 64\nblock_size = 15\n\n[[zone]]\nname = \"near\"\nkind = \"stop\"\n"
           "source = \"stereo\"\ndistance_m = 1.0\nregion_px = [[100, 80], [220, 80], [220, 160], [100, 160]]\n"
           "min_area_px = 400\n";
}

Frame pair(int64_t index, cv::Size size) {
    Frame f = scene(index, size);
    f.right = scene(index + 1000, size).image;
    return f;
}

}  // namespace

TEST(FrameProcessor, ACalibratedStereoSensorReportsItsCalibration) {
    const std::string dir = ::testing::TempDir();
    const std::string cal = write_stereo_calibration(dir + "/stereo-fp.yaml", {320, 240});
    Rig rig(stereo_toml(cal));
    EXPECT_STREQ(rig.processor->ranging().kind(), "stereo");
    const Report r = rig.run(pair(0, {320, 240}));
    // The bug this guards: the flag came from the mono calibration, which a stereo sensor never has.
    EXPECT_TRUE(r.calibration_loaded);
    EXPECT_FALSE(r.faults & bit(Fault::NoCalibration));
    std::remove(cal.c_str());
}

TEST(FrameProcessor, StereoWithoutItsCalibrationIsFaultNoCalibration) {
    Rig rig(stereo_toml("/nonexistent/stereo.yaml"));
    const Report r = rig.run(pair(0, {320, 240}));
    EXPECT_FALSE(r.calibration_loaded);
    EXPECT_TRUE(r.faults & bit(Fault::NoCalibration));
    EXPECT_FALSE(r.zones[0].output_on);
    EXPECT_NE(rig.processor->ranging().calibration_problem().find("/nonexistent/stereo.yaml"), std::string::npos);
}

TEST(FrameProcessor, StereoCalibratedForAnotherSizeIsDroppedOnTheFirstFrame) {
    const std::string cal = write_stereo_calibration(::testing::TempDir() + "/stereo-640.yaml", {640, 480});
    Rig rig(stereo_toml(cal));
    const Report r = rig.run(pair(0, {320, 240}));
    EXPECT_FALSE(r.calibration_loaded);
    EXPECT_TRUE(r.faults & bit(Fault::NoCalibration));
    EXPECT_NE(rig.processor->ranging().calibration_problem().find("640x480"), std::string::npos);
    std::remove(cal.c_str());
}

TEST(FrameProcessor, AStereoPairWithoutItsRightImageIsCorrupt) {
    const std::string cal = write_stereo_calibration(::testing::TempDir() + "/stereo-r.yaml", {320, 240});
    Rig rig(stereo_toml(cal));
    rig.run(pair(0, {320, 240}));
    const Report r = rig.run(scene(1, {320, 240}));
    EXPECT_TRUE(r.faults & bit(Fault::CorruptFrame));
    EXPECT_FALSE(r.zones[0].output_on);
    std::remove(cal.c_str());
}

TEST(FrameProcessor, ZoneThresholdsWrittenFromOutsideApplyAtTheNextFrame) {
    Rig rig(kMono);
    const cv::Size size(320, 240);
    Report r;
    for (int i = 0; i < 5; ++i) r = rig.run(scene(i, size, 150));  // 0.8 m: at the threshold's edge
    // 1.0 m away (120 px): clear at 0.8 m, in alarm once the zone reaches 1.5 m.
    for (int i = 5; i < 10; ++i) r = rig.run(scene(i, size, 120));
    EXPECT_FALSE(r.zones[0].alarm);
    rig.control.set_zone(0, 1.5, std::nullopt);
    for (int i = 10; i < 16; ++i) r = rig.run(scene(i, size, 120));
    EXPECT_TRUE(r.zones[0].alarm);
    EXPECT_FALSE(r.zones[0].output_on);
}

TEST(FrameProcessor, CountResetsAndCountsGoThroughTheStateFolder) {
    const std::string dir = ::testing::TempDir() + "/fp-state";
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    const std::string toml = kMono + "\n[motion]\nenabled = true\n\n[[line]]\nname = \"door\"\nfrom_px = [160, 0]\n"
                                     "to_px = [160, 239]\n";
    Rig rig(toml, std::nullopt, dir);
    ASSERT_TRUE(rig.processor->counting());
    rig.processor->restore_counts({{"door", 5, 3}});
    Report r = rig.run(scene(0, {320, 240}));
    ASSERT_EQ(r.lines.size(), 1u);
    EXPECT_EQ(r.lines[0].in, 5u);
    EXPECT_EQ(r.lines[0].out, 3u);
    rig.control.request_count_reset(-1);
    r = rig.run(scene(1, {320, 240}));
    EXPECT_EQ(r.lines[0].in, 0u);
    std::string err;
    ASSERT_TRUE(rig.processor->save_counts(err)) << err;
    const auto saved = rig.store.load_counts(err);
    ASSERT_EQ(saved.size(), 1u);
    EXPECT_EQ(saved[0].in, 0u);
    std::filesystem::remove_all(dir);
}

TEST(FrameProcessor, RefusedSavedStateIsFaultStateInvalidUntilAcknowledged) {
    const std::string toml = kMono + "\n[motion]\nenabled = true\n\n[[line]]\nname = \"door\"\nfrom_px = [160, 0]\n"
                                     "to_px = [160, 239]\n";
    const std::string dir = ::testing::TempDir() + "/fp-refused";
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    Rig rig(toml, std::nullopt, dir);
    rig.processor->refuse_saved_counts(true);
    rig.processor->refuse_saved_settings();
    Report r = rig.run(scene(0, {320, 240}));
    EXPECT_TRUE(r.faults & bit(Fault::StateInvalid));
    EXPECT_FALSE(r.zones[0].output_on);
    // A count reset acknowledges the counts; the settings stay refused until a zone is written.
    rig.control.request_count_reset(-1);
    r = rig.run(scene(1, {320, 240}));
    EXPECT_TRUE(r.faults & bit(Fault::StateInvalid));
    rig.control.set_zone(0, 0.8, 0.05);
    r = rig.run(scene(2, {320, 240}));
    EXPECT_FALSE(r.faults & bit(Fault::StateInvalid));
    EXPECT_TRUE(std::filesystem::exists(dir + "/settings.json"));
    std::filesystem::remove_all(dir);
}

TEST(FrameProcessor, AStateFolderThatRefusesASaveIsFaultStateUnwritable) {
    const std::string toml = kMono + "\n[motion]\nenabled = true\n\n[[line]]\nname = \"door\"\nfrom_px = [160, 0]\n"
                                     "to_px = [160, 239]\n";
    // A folder that does not exist (and is not made here): every save fails, as on a full or read-only disk.
    Rig rig(toml, std::nullopt, "/nonexistent/ranged-state");
    // The first frame's counts are new, so they are saved on it, and the save is refused.
    Report r = rig.run(scene(0, {320, 240}));
    EXPECT_TRUE(r.faults & bit(Fault::StateUnwritable));
    EXPECT_FALSE(r.zones[0].output_on);
    r = rig.run(scene(1, {320, 240}));
    EXPECT_TRUE(r.faults & bit(Fault::StateUnwritable)) << "stays until a save succeeds";
}

// Every active fault says why, in the report (the record's fault_causes, the log, the status line): a dark
// image gives its grey level, a calibration for another size both sizes, a stale camera the time without a
// frame and a lost one the error of its last re-open.
TEST(FrameProcessor, EachActiveFaultCarriesItsCause) {
    const std::string cal = write_stereo_calibration(::testing::TempDir() + "/stereo-cause.yaml", {640, 480});
    Rig stereo(stereo_toml(cal));
    Report r = stereo.run(pair(0, {320, 240}));
    ASSERT_TRUE(r.faults & bit(Fault::NoCalibration));
    const std::string why = cause_of(r.fault_causes, Fault::NoCalibration);
    EXPECT_NE(why.find("calibrated for 640x480"), std::string::npos) << why;
    EXPECT_NE(why.find("320x240"), std::string::npos) << why;
    std::remove(cal.c_str());

    Rig mono(kMono);
    Frame dark = scene(0, {320, 240});
    dark.image.setTo(cv::Scalar(2, 2, 2));
    r = mono.run(dark);
    ASSERT_TRUE(r.faults & bit(Fault::ImageDark));
    EXPECT_NE(cause_of(r.fault_causes, Fault::ImageDark).find("mean grey level 2.0 is below dark_level"),
              std::string::npos)
        << cause_of(r.fault_causes, Fault::ImageDark);

    FrameContext context;
    context.since_frame_ms = 740;
    context.camera_error = "/dev/video0: cannot open: No such file or directory";
    const Report idle = mono.processor->idle(true, true, context);
    EXPECT_EQ(cause_of(idle.fault_causes, Fault::StaleFrames).rfind("no frame for 740 ms (stale_ms ", 0), 0u)
        << cause_of(idle.fault_causes, Fault::StaleFrames);
    EXPECT_EQ(cause_of(idle.fault_causes, Fault::CameraLost),
              "/dev/video0: cannot open: No such file or directory; re-opening with backoff");
    // A fault with nothing more specific to say falls back to the fault table's meaning.
    EXPECT_EQ(cause_of(FaultCauses{}, Fault::SinkFailed), kFaultTable[static_cast<size_t>(Fault::SinkFailed)].meaning);
}
