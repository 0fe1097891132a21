// v4l2: a V4L2 camera read by direct streaming I/O (mmap buffers), not through cv::VideoCapture:
// we need the driver's CLOCK_MONOTONIC timestamps for stereo pairing and latency, control over the
// buffer count (each queued buffer is a frame of delay), manual exposure and gain, and a clean
// ENODEV when the camera is unplugged so the capture thread can re-open it.
//
// URI: v4l2:DEVICE[?width=640&height=480&fps=30&format=MJPG&exposure_us=2000&gain=16&buffers=3]
// DEVICE is a path (/dev/video0, or a stable /dev/v4l/by-id/... link) or an index (0 = /dev/video0).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "capture/source.hpp"

namespace ranged {

struct V4l2Options {
    std::string device;
    int width_px = 640;
    int height_px = 480;
    double fps = 30.0;
    std::string format = "auto";  // auto | MJPG | YUYV | GREY | BGR3
    std::optional<int> exposure_us;  // manual exposure; unset: the camera's auto exposure
    std::optional<int> gain;         // manual gain in the driver's units; unset: left as it is
    int buffers = 3;                 // fewest that keep up: one being filled, one ready, one being read
};

// Parses the part after "v4l2:". On a bad option returns false and names it in `error`.
bool parse_v4l2_uri(const std::string& spec, V4l2Options& out, std::string& error);

class V4l2Source : public FrameSource {
public:
    // fps() is the asked rate until open() reads the driver's.
    explicit V4l2Source(V4l2Options options) : opt_(std::move(options)), fps_(opt_.fps) {}
    ~V4l2Source() override;
    V4l2Source(const V4l2Source&) = delete;
    V4l2Source& operator=(const V4l2Source&) = delete;

    bool open(std::string& error) override;
    void close() override;
    ReadStatus read(Frame& frame) override;
    bool live() const override { return true; }
    double fps() const override { return fps_; }
    std::string describe() const override;
    std::optional<std::string> set_controls(const CameraControls& controls) override;
    std::optional<std::string> check_controls(const CameraControls& controls) override;
    uint64_t driver_drops() const override { return driver_drops_; }
    bool absent() const override { return absent_; }

private:
    bool set_control(uint32_t id, const char* name, int64_t value, std::string& error);
    // The camera has the control and the value is in its range (nothing is set).
    bool check_control(uint32_t id, const char* name, int64_t value, std::string& error);
    bool apply_exposure_and_gain(std::string& error);
    bool decode(const uint8_t* data, size_t bytes, cv::Mat& out) const;

    struct Buffer {
        void* start = nullptr;
        size_t length = 0;
    };
    V4l2Options opt_;
    int fd_ = -1;
    uint32_t pixelformat_ = 0;
    int width_ = 0, height_ = 0, stride_ = 0;
    double fps_ = 30.0;
    bool absent_ = false;
    std::vector<Buffer> buffers_;
    int64_t next_index_ = 0;
    uint64_t driver_drops_ = 0;  // frames the driver had ready that we skipped for a newer one
};

}  // namespace ranged
