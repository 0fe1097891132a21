// libcamera: a CSI camera (or any camera libcamera drives) through libcamera's request loop, in the
// way rpicam-apps does it: configure one stream, allocate its buffers, keep every request queued,
// take the newest completed one; a camera that stops completing requests for timeout_ms is treated as
// lost, and the capture thread stops and restarts it.
//
// URI: libcamera:INDEX or libcamera:ID[?width=640&height=480&fps=30&buffers=4&timeout_ms=1000]
// INDEX counts the cameras in libcamera's order (0 = the first); ID is libcamera's camera id.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <optional>
#include <mutex>
#include <string>

#include "capture/source.hpp"

namespace libcamera {
class Camera;
class ControlList;
class CameraManager;
class FrameBuffer;
class FrameBufferAllocator;
class Request;
class Stream;
}  // namespace libcamera

namespace ranged {

struct LibcameraOptions {
    std::string camera = "0";
    int width_px = 640;
    int height_px = 480;
    double fps = 30.0;
    int buffers = 4;
    int timeout_ms = 1000;
    std::optional<int> exposure_us;  // manual exposure; unset: the camera's auto exposure
    std::optional<double> gain;      // manual analogue gain (1.0 = unity); unset: automatic
};

bool parse_libcamera_uri(const std::string& spec, LibcameraOptions& out, std::string& error);

class LibcameraSource : public FrameSource {
public:
    explicit LibcameraSource(LibcameraOptions options);
    ~LibcameraSource() override;
    LibcameraSource(const LibcameraSource&) = delete;
    LibcameraSource& operator=(const LibcameraSource&) = delete;

    bool open(std::string& error) override;
    void close() override;
    ReadStatus read(Frame& frame) override;
    bool live() const override { return true; }
    // libcamera does not see the camera (not plugged in yet, or another index): start-up waits for it.
    bool absent() const override { return absent_; }
    double fps() const override { return opt_.fps; }
    std::string describe() const override;
    std::optional<std::string> set_controls(const CameraControls& controls) override;
    std::optional<std::string> check_controls(const CameraControls& controls) override;
    uint64_t driver_drops() const override { return drops_; }

private:
    void on_request_completed(libcamera::Request* request);
    void on_camera_removed(std::shared_ptr<libcamera::Camera> camera);
    bool convert(libcamera::FrameBuffer* buffer, cv::Mat& out) const;
    // Why the camera cannot take these (no such control, outside its range); nullopt when it can.
    std::optional<std::string> controls_problem(const CameraControls& c) const;
    void add_controls(libcamera::ControlList& list, const CameraControls& c) const;

    LibcameraOptions opt_;
    std::unique_ptr<libcamera::CameraManager> manager_;
    std::shared_ptr<libcamera::Camera> camera_;
    std::unique_ptr<libcamera::FrameBufferAllocator> allocator_;
    libcamera::Stream* stream_ = nullptr;
    std::vector<std::unique_ptr<libcamera::Request>> requests_;
    std::map<const libcamera::FrameBuffer*, std::pair<void*, size_t>> maps_;  // mmap of each buffer
    uint32_t pixel_format_ = 0;  // DRM fourcc of the configured stream
    int width_ = 0, height_ = 0, stride_ = 0;
    std::string id_;
    bool absent_ = false;

    std::mutex mutex_;
    std::condition_variable cv_;
    std::deque<libcamera::Request*> completed_;
    bool removed_ = false;
    bool started_ = false;
    int64_t last_frame_ns_ = 0;
    int64_t next_index_ = 0;
    uint64_t drops_ = 0;
    std::optional<CameraControls> pending_;  // set on the next request queued (the capture thread's own)
};

}  // namespace ranged
