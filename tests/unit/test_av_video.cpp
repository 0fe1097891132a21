// The FFmpeg reader of video files: a whole file plays to its end, a file cut short is an error (not an end),
// a file that is no video is refused at open; and the capture thread ends on a failed source with `failed` set
// (which makes the daemon exit 1). Damaged frames inside a file are tested end to end in
// tests/integration/test_damaged_video.py, where the damage is put into one frame's bytes.
#include <gtest/gtest.h>

#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "capture/av_video.hpp"
#include "capture/capture_thread.hpp"
#include "capture/mailbox.hpp"

using namespace ranged;
namespace fs = std::filesystem;

namespace {

constexpr int kFrames = 60;

// An MJPEG AVI of kFrames frames, each with a white square further right; AVI declares its frame count.
fs::path write_video(const std::string& name) {
    const fs::path path = fs::temp_directory_path() / ("ranged-unit-" + std::to_string(::getpid()) + "-" + name);
    cv::VideoWriter writer(path.string(), cv::CAP_FFMPEG, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 30.0,
                           cv::Size(160, 120));
    EXPECT_TRUE(writer.isOpened());
    for (int i = 0; i < kFrames; ++i) {
        cv::Mat img(120, 160, CV_8UC3, cv::Scalar(20, 20, 20));
        cv::rectangle(img, cv::Rect(10 + 10 * i, 40, 20, 20), cv::Scalar(255, 255, 255), cv::FILLED);
        writer.write(img);
    }
    writer.release();
    return path;
}

struct Played {
    int frames = 0, damaged = 0;
    AvVideo::Result last = AvVideo::Result::End;
};

Played play(AvVideo& video) {
    Played p;
    cv::Mat img;
    for (;;) {
        p.last = video.next(img);
        if (p.last == AvVideo::Result::Frame) {
            ++p.frames;
            EXPECT_EQ(img.size(), cv::Size(160, 120));
            EXPECT_EQ(img.type(), CV_8UC3);
        } else if (p.last == AvVideo::Result::Damaged) {
            ++p.damaged;
        } else {
            return p;
        }
    }
}

}  // namespace

TEST(AvVideo, AWholeFilePlaysToItsEndAtItsRate) {
    const auto path = write_video("whole.avi");
    AvVideo video;
    std::string error;
    ASSERT_TRUE(video.open(path.string(), false, 1 << 24, error)) << error;
    EXPECT_DOUBLE_EQ(video.fps(), 30.0);
    const Played p = play(video);
    EXPECT_EQ(p.frames, kFrames);
    EXPECT_EQ(p.damaged, 0);
    EXPECT_EQ(p.last, AvVideo::Result::End);
    // --loop: from the first frame again.
    ASSERT_TRUE(video.rewind());
    EXPECT_EQ(play(video).frames, kFrames);
    fs::remove(path);
}

TEST(AvVideo, AFileCutShortIsAFailureThatSaysHowManyFramesNeverCame) {
    const auto path = write_video("cut.avi");
    fs::resize_file(path, fs::file_size(path) * 3 / 4);  // past the headers, before the last frames
    AvVideo video;
    std::string error;
    ASSERT_TRUE(video.open(path.string(), false, 1 << 24, error)) << error;
    const Played p = play(video);
    EXPECT_GT(p.frames, 0);
    EXPECT_LT(p.frames, kFrames);
    EXPECT_EQ(p.last, AvVideo::Result::Failed);
    EXPECT_NE(video.failure().find("of the " + std::to_string(kFrames) + " frames its container declares"),
              std::string::npos)
        << video.failure();
    fs::remove(path);
}

TEST(AvVideo, FramesLargerThanTheLimitAreDamaged) {
    const auto path = write_video("large.avi");
    AvVideo video;
    std::string error;
    ASSERT_TRUE(video.open(path.string(), false, 160 * 120 - 1, error)) << error;
    const Played p = play(video);
    EXPECT_EQ(p.frames, 0);
    EXPECT_EQ(p.damaged, kFrames);
    fs::remove(path);
}

TEST(AvVideo, AFileThatIsNoVideoIsRefusedAtOpenWithFfmpegsReason) {
    const fs::path path = fs::temp_directory_path() / ("ranged-unit-" + std::to_string(::getpid()) + "-text.avi");
    std::ofstream(path) << "not a video at all\n";
    AvVideo video;
    std::string error;
    EXPECT_FALSE(video.open(path.string(), false, 1 << 24, error));
    EXPECT_FALSE(error.empty());
    fs::remove(path);
}

namespace {

// Two good frames, then a read that fails.
class FailingSource : public FrameSource {
public:
    bool open(std::string&) override { return true; }
    ReadStatus read(Frame& frame) override {
        if (reads_ == 2) return ReadStatus::Failed;
        frame.image = cv::Mat(4, 4, CV_8UC3, cv::Scalar::all(0));
        frame.index = reads_++;
        return ReadStatus::Ok;
    }
    bool live() const override { return false; }
    double fps() const override { return 30.0; }
    std::string describe() const override { return "failing"; }
    std::string failure() const override { return "failing: an I/O error"; }

private:
    int64_t reads_ = 0;
};

}  // namespace

TEST(CaptureThread, AFailedSourceEndsTheThreadMarkedFailedAfterItsGoodFrames) {
    FailingSource source;
    Mailbox<Frame> mailbox(MailboxPolicy::Lossless);
    CaptureThread thread(source, mailbox, false, 0);
    std::vector<int64_t> got;
    Frame f;
    while (mailbox.take(f, std::chrono::milliseconds(5000)) == TakeStatus::Item) got.push_back(f.index);
    EXPECT_EQ(got, (std::vector<int64_t>{0, 1}));
    EXPECT_TRUE(thread.stats().ended);
    EXPECT_TRUE(thread.stats().failed);
}
