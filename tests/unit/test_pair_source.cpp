// Two sources as one stereo pair: recordings pair frame by frame, live cameras by timestamp (within half a
// frame period), and a frame missing on one side skips or ends the pair but never mixes two moments.
#include <gtest/gtest.h>

#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "capture/pair_source.hpp"

using namespace ranged;

namespace {

struct Step {
    ReadStatus status;
    double time_s;
};

// What the pair did to a source, kept outside it because the pair owns the source.
struct Probe {
    int opens = 0, closes = 0, reads = 0;
};

// Plays a script of read results. Each read takes the next step; an Ok frame is a small image whose pixel
// carries the source's tag and the step number, so a test can tell which frames were put together.
class ScriptedSource : public FrameSource {
public:
    ScriptedSource(char tag, bool live, std::vector<Step> steps, std::shared_ptr<Probe> probe)
        : tag_(tag), live_(live), steps_(std::move(steps)), probe_(std::move(probe)) {}

    ScriptedSource& failing_open(std::string error) {
        open_error_ = std::move(error);
        return *this;
    }
    ScriptedSource& with_fps(double fps) {
        fps_ = fps;
        return *this;
    }
    ScriptedSource& with_driver_drops(uint64_t n) {
        driver_drops_ = n;
        return *this;
    }

    bool open(std::string& error) override {
        ++probe_->opens;
        if (open_error_.empty()) return true;
        error = open_error_;
        return false;
    }
    void close() override { ++probe_->closes; }
    ReadStatus read(Frame& frame) override {
        ++probe_->reads;
        if (next_ >= steps_.size()) return ReadStatus::EndOfStream;
        const size_t step = next_++;
        if (steps_[step].status != ReadStatus::Ok) return steps_[step].status;
        frame.image = cv::Mat(4, 4, CV_8UC3, cv::Scalar(static_cast<double>(step), tag_, 0));
        frame.index = static_cast<int64_t>(step);
        frame.time_s = steps_[step].time_s;
        return ReadStatus::Ok;
    }
    bool live() const override { return live_; }
    double fps() const override { return fps_; }
    std::string describe() const override { return std::string(1, tag_) + "-cam"; }
    uint64_t driver_drops() const override { return driver_drops_; }

private:
    char tag_;
    bool live_;
    std::vector<Step> steps_;
    std::shared_ptr<Probe> probe_;
    std::string open_error_;
    double fps_ = 10.0;
    uint64_t driver_drops_ = 0;
    size_t next_ = 0;
};

std::vector<Step> frames_at(std::initializer_list<double> times) {
    std::vector<Step> out;
    for (double t : times) out.push_back({ReadStatus::Ok, t});
    return out;
}

// Which step of which source an image came from: "L3" is the left source's fourth read.
std::string origin(const cv::Mat& image) {
    if (image.empty()) return "none";
    const cv::Vec3b px = image.at<cv::Vec3b>(0, 0);
    return std::string(1, static_cast<char>(px[1])) + std::to_string(px[0]);
}

// A pair over two scripted sources, with probes to see what it did to each.
struct Rig {
    std::shared_ptr<Probe> left = std::make_shared<Probe>(), right = std::make_shared<Probe>();
    std::unique_ptr<ScriptedSource> l, r;

    Rig(bool live, std::vector<Step> left_steps, std::vector<Step> right_steps)
        : l(std::make_unique<ScriptedSource>('L', live, std::move(left_steps), left)),
          r(std::make_unique<ScriptedSource>('R', live, std::move(right_steps), right)) {}

    // Builds the pair (the sources move into it: configure them first) and opens it.
    std::unique_ptr<PairSource> open() {
        auto pair = std::make_unique<PairSource>(std::move(l), std::move(r));
        std::string error;
        EXPECT_TRUE(pair->open(error)) << error;
        return pair;
    }
};

}  // namespace

TEST(PairSource, OpensBothAndDescribesThePair) {
    Rig rig(false, {}, {});
    rig.l->with_fps(25.0);
    auto pair = rig.open();
    EXPECT_EQ(rig.left->opens, 1);
    EXPECT_EQ(rig.right->opens, 1);
    EXPECT_FALSE(pair->live());
    EXPECT_EQ(pair->fps(), 25.0);  // the left camera sets the pace
    EXPECT_EQ(pair->describe(), "pair(L-cam, R-cam)");
    pair->close();
    EXPECT_EQ(rig.left->closes, 1);
    EXPECT_EQ(rig.right->closes, 1);
}

TEST(PairSource, ALeftThatFailsToOpenIsReportedAndTheRightIsNotOpened) {
    Rig rig(true, {}, {});
    rig.l->failing_open("/dev/video0: no such device");
    PairSource pair(std::move(rig.l), std::move(rig.r));
    std::string error;
    EXPECT_FALSE(pair.open(error));
    EXPECT_EQ(error, "/dev/video0: no such device");
    EXPECT_EQ(rig.right->opens, 0);
}

TEST(PairSource, ARightThatFailsToOpenClosesTheLeft) {
    // The left camera must not stay streaming (and held) when the pair cannot start.
    Rig rig(true, {}, {});
    rig.r->failing_open("/dev/video2: busy");
    PairSource pair(std::move(rig.l), std::move(rig.r));
    std::string error;
    EXPECT_FALSE(pair.open(error));
    EXPECT_EQ(error, "/dev/video2: busy");
    EXPECT_EQ(rig.left->opens, 1);
    EXPECT_EQ(rig.left->closes, 1);
}

TEST(PairSource, ALiveCameraIsNotPairedWithARecording) {
    // A recording plays at its own pace and has no driver timestamps: no pairing rule fits both.
    auto left = std::make_shared<Probe>(), right = std::make_shared<Probe>();
    PairSource pair(std::make_unique<ScriptedSource>('L', true, std::vector<Step>{}, left),
                    std::make_unique<ScriptedSource>('R', false, std::vector<Step>{}, right));
    std::string error;
    EXPECT_FALSE(pair.open(error));
    EXPECT_NE(error.find("live camera only with another live camera"), std::string::npos) << error;
    EXPECT_EQ(left->closes, 1);
    EXPECT_EQ(right->closes, 1);
}

TEST(PairSource, RecordingsPairFrameByFrameWhateverTheirTimestamps) {
    // Two files recorded with different clocks: the n-th frame of one goes with the n-th of the other.
    Rig rig(false, frames_at({0.0, 0.1, 0.2}), frames_at({7.0, 7.5, 9.0}));
    auto pair = rig.open();
    for (int k = 0; k < 3; ++k) {
        SCOPED_TRACE(k);
        Frame f;
        ASSERT_EQ(pair->read(f), ReadStatus::Ok);
        EXPECT_EQ(origin(f.image), "L" + std::to_string(k));
        EXPECT_EQ(origin(f.right), "R" + std::to_string(k));
        EXPECT_EQ(f.index, k);                 // the left file's frame number
        EXPECT_DOUBLE_EQ(f.time_s, 0.1 * k);  // and its time
    }
    Frame f;
    EXPECT_EQ(pair->read(f), ReadStatus::EndOfStream);
    EXPECT_EQ(pair->driver_drops(), 0u);
}

TEST(PairSource, TheShorterRecordingEndsThePair) {
    for (const bool left_shorter : {true, false}) {
        SCOPED_TRACE(left_shorter ? "left shorter" : "right shorter");
        const std::vector<Step> two = frames_at({0, 1}), three = frames_at({0, 1, 2});
        Rig rig(false, left_shorter ? two : three, left_shorter ? three : two);
        auto pair = rig.open();
        Frame f;
        EXPECT_EQ(pair->read(f), ReadStatus::Ok);
        EXPECT_EQ(pair->read(f), ReadStatus::Ok);
        Frame last;
        EXPECT_EQ(pair->read(last), ReadStatus::EndOfStream);
        EXPECT_TRUE(last.right.empty());  // the longer side's extra frame is not passed on alone
    }
}

TEST(PairSource, ACorruptFrameInARecordingSkipsThatPairOnlyAndKeepsTheOthersAligned) {
    // Both sides are read even when one fails, so frame n still meets frame n afterwards.
    Rig rig(false, {{ReadStatus::Ok, 0.0}, {ReadStatus::Corrupt, 0.1}, {ReadStatus::Ok, 0.2}},
            frames_at({0.0, 0.1, 0.2}));
    auto pair = rig.open();
    Frame f0, f1, f2;
    ASSERT_EQ(pair->read(f0), ReadStatus::Ok);
    EXPECT_EQ(pair->read(f1), ReadStatus::Corrupt);
    EXPECT_TRUE(f1.right.empty());  // the good right frame of that pair is not delivered without its left
    ASSERT_EQ(pair->read(f2), ReadStatus::Ok);
    EXPECT_EQ(origin(f2.image), "L2");
    EXPECT_EQ(origin(f2.right), "R2");
    EXPECT_EQ(rig.left->reads, 3);
    EXPECT_EQ(rig.right->reads, 3);
}

TEST(PairSource, ACorruptRightFrameInARecordingIsACorruptPair) {
    Rig rig(false, frames_at({0.0, 0.1}), {{ReadStatus::Corrupt, 0.0}, {ReadStatus::Ok, 0.1}});
    auto pair = rig.open();
    Frame f;
    EXPECT_EQ(pair->read(f), ReadStatus::Corrupt);
    ASSERT_EQ(pair->read(f), ReadStatus::Ok);
    EXPECT_EQ(origin(f.image), "L1");
    EXPECT_EQ(origin(f.right), "R1");
}

TEST(PairSource, ASideThatFailsFailsThePairEvenWhenTheOtherEnds) {
    // A side that cannot be read on (an I/O error) is an error of the pair, not the end of a recording: the
    // daemon must exit non-zero for it whatever the other side does.
    for (const bool left_fails : {true, false}) {
        SCOPED_TRACE(left_fails ? "left fails" : "right fails");
        const std::vector<Step> fails = {{ReadStatus::Ok, 0.0}, {ReadStatus::Failed, 0.1}};
        const std::vector<Step> ends = frames_at({0.0});
        Rig rig(false, left_fails ? fails : ends, left_fails ? ends : fails);
        auto pair = rig.open();
        Frame f;
        ASSERT_EQ(pair->read(f), ReadStatus::Ok);
        EXPECT_EQ(pair->read(f), ReadStatus::Failed);
    }
}

TEST(PairSource, LiveFramesInStepArePaired) {
    // 10 fps: stamps within 50 ms belong together. The pair numbers its own frames.
    Rig rig(true, frames_at({1.000, 1.100, 1.200}), frames_at({1.010, 1.095, 1.230}));
    auto pair = rig.open();
    for (int k = 0; k < 3; ++k) {
        SCOPED_TRACE(k);
        Frame f;
        ASSERT_EQ(pair->read(f), ReadStatus::Ok);
        EXPECT_EQ(origin(f.image), "L" + std::to_string(k));
        EXPECT_EQ(origin(f.right), "R" + std::to_string(k));
        EXPECT_EQ(f.index, k);
    }
    EXPECT_EQ(pair->driver_drops(), 0u);
}

TEST(PairSource, LiveStampsExactlyHalfAPeriodApartStillPair) {
    // "More than half a frame period" is not a pair; exactly half is. 4 fps: 0.125 s, exact in binary.
    Rig rig(true, frames_at({1.0}), frames_at({1.125}));
    rig.l->with_fps(4.0);
    auto pair = rig.open();
    Frame f;
    ASSERT_EQ(pair->read(f), ReadStatus::Ok);
    EXPECT_EQ(pair->driver_drops(), 0u);
}

TEST(PairSource, ALateRightFrameDropsTheOlderLeftOne) {
    // The right camera missed the moment of the left's first frame: the left frame has no partner and is
    // dropped (and counted), and the left's next frame pairs with the right's.
    Rig rig(true, frames_at({1.0, 1.1}), frames_at({1.1}));
    auto pair = rig.open();
    Frame f;
    ASSERT_EQ(pair->read(f), ReadStatus::Ok);
    EXPECT_EQ(origin(f.image), "L1");
    EXPECT_EQ(origin(f.right), "R0");
    EXPECT_DOUBLE_EQ(f.time_s, 1.1);
    EXPECT_EQ(f.index, 0);
    EXPECT_EQ(pair->driver_drops(), 1u);
}

TEST(PairSource, AFrameMissingOnTheLeftDropsTheRightsUnmatchedOne) {
    // The left camera skipped 1.1: the right's 1.1 has no partner, 1.2 pairs with 1.2.
    Rig rig(true, frames_at({1.0, 1.2}), frames_at({1.0, 1.1, 1.2}));
    auto pair = rig.open();
    Frame a, b;
    ASSERT_EQ(pair->read(a), ReadStatus::Ok);
    EXPECT_EQ(origin(a.right), "R0");
    ASSERT_EQ(pair->read(b), ReadStatus::Ok);
    EXPECT_EQ(origin(b.image), "L1");
    EXPECT_EQ(origin(b.right), "R2");
    EXPECT_EQ(b.index, 1);
    EXPECT_EQ(pair->driver_drops(), 1u);
}

TEST(PairSource, LiveSidesThatNeverMeetTimeOutInsteadOfMixing) {
    // The right camera is far ahead (its clock or its stream is broken): after a few tries the pair gives
    // up for this round with Timeout ("ask again"), and no mismatched pair is ever delivered.
    Rig rig(true, frames_at({1.0, 1.1, 1.2, 1.3, 1.4, 1.5, 1.6}), frames_at({10.0, 10.1}));
    auto pair = rig.open();
    Frame f;
    EXPECT_EQ(pair->read(f), ReadStatus::Timeout);
    EXPECT_TRUE(f.image.empty());
    EXPECT_TRUE(f.right.empty());
    EXPECT_EQ(rig.left->reads, 5);  // its first frame and four tries to catch up
    EXPECT_EQ(rig.right->reads, 1);
    EXPECT_EQ(pair->driver_drops(), 4u);
}

TEST(PairSource, ALiveSideWithNoFrameEndsTheReadWithItsStatus) {
    {
        SCOPED_TRACE("left times out: the right is not read, so no right frame is wasted");
        Rig rig(true, {{ReadStatus::Timeout, 0}}, frames_at({1.0}));
        auto pair = rig.open();
        Frame f;
        EXPECT_EQ(pair->read(f), ReadStatus::Timeout);
        EXPECT_EQ(rig.right->reads, 0);
    }
    {
        SCOPED_TRACE("right is lost");
        Rig rig(true, frames_at({1.0}), {{ReadStatus::Lost, 0}});
        auto pair = rig.open();
        Frame f;
        EXPECT_EQ(pair->read(f), ReadStatus::Lost);
        EXPECT_TRUE(f.image.empty());  // the left frame is not delivered alone
    }
    {
        SCOPED_TRACE("the left is lost while catching up");
        Rig rig(true, {{ReadStatus::Ok, 1.0}, {ReadStatus::Lost, 0}}, frames_at({1.1}));
        auto pair = rig.open();
        Frame f;
        EXPECT_EQ(pair->read(f), ReadStatus::Lost);
        EXPECT_TRUE(f.right.empty());
    }
    {
        SCOPED_TRACE("the right times out while catching up");
        Rig rig(true, frames_at({1.1}), {{ReadStatus::Ok, 1.0}, {ReadStatus::Timeout, 0}});
        auto pair = rig.open();
        Frame f;
        EXPECT_EQ(pair->read(f), ReadStatus::Timeout);
        EXPECT_TRUE(f.image.empty());
    }
}

TEST(PairSource, ReadsGoOnAfterATimeout) {
    // A round that ended on one side's Timeout does not stick: the next read pairs the frames that follow.
    Rig rig(true, frames_at({1.0, 2.0}), {{ReadStatus::Timeout, 0}, {ReadStatus::Ok, 2.01}});
    auto pair = rig.open();
    Frame f;
    EXPECT_EQ(pair->read(f), ReadStatus::Timeout);
    ASSERT_EQ(pair->read(f), ReadStatus::Ok);
    EXPECT_EQ(origin(f.image), "L1");
    EXPECT_EQ(origin(f.right), "R1");
    EXPECT_EQ(f.index, 0);  // the first pair delivered
}

TEST(PairSource, DriverDropsAddBothCamerasAndTheUnpairedFrames) {
    Rig rig(true, frames_at({1.0, 1.1}), frames_at({1.1}));
    rig.l->with_driver_drops(3);
    rig.r->with_driver_drops(5);
    auto pair = rig.open();
    Frame f;
    ASSERT_EQ(pair->read(f), ReadStatus::Ok);
    EXPECT_EQ(pair->driver_drops(), 3u + 5u + 1u);
}
