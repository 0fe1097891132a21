// file: sources: a video file, or an image glob read in sorted order.
#pragma once

#include <opencv2/core.hpp>
#include <vector>

#include "capture/av_video.hpp"
#include "capture/source.hpp"

namespace ranged {

class FileSource : public FrameSource {
public:
    FileSource(std::string path, double default_fps, long max_image_px = 16777216, bool loop = false)
        : path_(std::move(path)), default_fps_(default_fps), max_image_px_(max_image_px), loop_(loop) {}
    bool open(std::string& error) override;
    ReadStatus read(Frame& frame) override;
    // A FIFO or device node is a live stream (it may stall, it is not paced); a regular file is a recording.
    bool live() const override { return stream_; }
    double fps() const override { return fps_; }
    std::string describe() const override;
    std::string failure() const override { return failure_; }

private:
    // An image file, or an empty Mat when it cannot be decoded or is larger than max_image_px_.
    cv::Mat read_image(const std::string& file);

    std::string path_;
    double default_fps_;
    long max_image_px_;
    bool loop_;
    double fps_ = 30.0;
    std::vector<std::string> images_;  // empty: a video
    AvVideo video_;
    std::string failure_;
    int64_t next_index_ = 0;
    bool stream_ = false;
};

}  // namespace ranged
