// libcamera capture. Requests complete on libcamera's own thread; we only queue them there and do
// the conversion on the capture thread, so libcamera's thread is never held up by our work.
#include "capture/libcamera_source.hpp"
#include "capture/uri_options.hpp"

#include <sys/mman.h>

#include <algorithm>
#include <chrono>
#include <sstream>

#include <libcamera/libcamera.h>
#include <libcamera/version.h>
#include <opencv2/imgproc.hpp>

#include "common/log.hpp"

namespace ranged {

LibcameraSource::LibcameraSource(LibcameraOptions options) : opt_(std::move(options)) {}

LibcameraSource::~LibcameraSource() { close(); }

std::string LibcameraSource::describe() const {
    std::ostringstream os;
    os << "libcamera:" << opt_.camera;
    if (camera_) os << " (" << id_ << ", " << width_ << "x" << height_ << ")";
    return os.str();
}

void LibcameraSource::close() {
    if (camera_) {
        if (started_) camera_->stop();
        started_ = false;
        camera_->requestCompleted.disconnect(this);
    }
    {
        std::lock_guard<std::mutex> lock(mutex_);
        completed_.clear();
    }
    requests_.clear();
    for (auto& [buffer, m] : maps_) munmap(m.first, m.second);
    maps_.clear();
    if (allocator_ && stream_) allocator_->free(stream_);
    allocator_.reset();
    stream_ = nullptr;
    if (camera_) camera_->release();
    camera_.reset();
    if (manager_) {
        manager_->cameraRemoved.disconnect(this);
        manager_->stop();
    }
    manager_.reset();
    removed_ = false;
}

bool LibcameraSource::open(std::string& error) {
    using namespace libcamera;
    close();
    auto fail = [&](const std::string& why) {
        error = "libcamera:" + opt_.camera + ": " + why;
        close();
        return false;
    };
    manager_ = std::make_unique<CameraManager>();
    if (int r = manager_->start(); r != 0) return fail("the camera manager did not start (" + std::to_string(r) + ")");
    std::string why;
    {
        // The list holds every camera: it must be gone before a failure stops the manager.
        const auto cameras = manager_->cameras();
        std::string ids;
        for (const auto& c : cameras) ids += (ids.empty() ? "" : ", ") + c->id();
        if (opt_.camera.find_first_not_of("0123456789") == std::string::npos) {
            // Digits only, but perhaps more than fit: an index past every camera either way.
            const size_t k = opt_.camera.size() > 9 ? cameras.size() : std::stoul(opt_.camera);
            if (k < cameras.size()) camera_ = cameras[k];
            else
                why = "no camera " + opt_.camera + "; libcamera sees " + std::to_string(cameras.size()) + " camera(s)" +
                      (cameras.empty() ? "" : " (" + ids + ")");
        } else {
            camera_ = manager_->get(opt_.camera);
            if (!camera_) why = "no camera with this id; libcamera sees: " + (ids.empty() ? "none" : ids);
        }
    }
    absent_ = !camera_;
    if (!camera_) return fail(why);
    id_ = camera_->id();
    if (camera_->acquire() != 0) {
        camera_.reset();
        return fail("the camera is in use by another process");
    }
    manager_->cameraRemoved.connect(this, &LibcameraSource::on_camera_removed);

    std::unique_ptr<CameraConfiguration> config = camera_->generateConfiguration({StreamRole::Viewfinder});
    if (!config || config->empty()) return fail("the camera gave no configuration for a viewfinder stream");
    StreamConfiguration& sc = config->at(0);
    // RGB888 is B, G, R in memory: OpenCV's order, no conversion. Failing that the driver's choice
    // among BGR888 and YUYV, which we convert.
    sc.pixelFormat = formats::RGB888;
    sc.size = Size(static_cast<unsigned>(opt_.width_px), static_cast<unsigned>(opt_.height_px));
    sc.bufferCount = static_cast<unsigned>(opt_.buffers);
    if (config->validate() == CameraConfiguration::Invalid) return fail("the configuration was refused");
    if (static_cast<int>(sc.size.width) != opt_.width_px || static_cast<int>(sc.size.height) != opt_.height_px)
        return fail("size " + std::to_string(opt_.width_px) + "x" + std::to_string(opt_.height_px) +
                    " is not offered (the camera would give " + sc.size.toString() + ")");
    if (sc.pixelFormat != formats::RGB888 && sc.pixelFormat != formats::BGR888 && sc.pixelFormat != formats::YUYV)
        return fail("the camera offers " + sc.pixelFormat.toString() + ", not RGB888, BGR888 or YUYV");
    if (camera_->configure(config.get()) != 0) return fail("configure failed");
    stream_ = sc.stream();
    pixel_format_ = sc.pixelFormat.fourcc();
    width_ = static_cast<int>(sc.size.width);
    height_ = static_cast<int>(sc.size.height);
    stride_ = static_cast<int>(sc.stride);

    allocator_ = std::make_unique<FrameBufferAllocator>(camera_);
    if (allocator_->allocate(stream_) < 0) return fail("buffers could not be allocated");
    for (const auto& buffer : allocator_->buffers(stream_)) {
        // One mapping per buffer: the planes of a buffer share one dmabuf here (single-plane formats).
        const auto& plane = buffer->planes()[0];
        const size_t length = static_cast<size_t>(plane.offset) + plane.length;
        void* p = mmap(nullptr, length, PROT_READ, MAP_SHARED, plane.fd.get(), 0);
        if (p == MAP_FAILED) return fail("a buffer could not be mapped");
        maps_[buffer.get()] = {p, length};
        std::unique_ptr<Request> request = camera_->createRequest();
        if (!request || request->addBuffer(stream_, buffer.get()) != 0) return fail("a request could not be made");
        requests_.push_back(std::move(request));
    }
    camera_->requestCompleted.connect(this, &LibcameraSource::on_request_completed);
    ControlList controls(controls::controls);
    const int64_t period_us = static_cast<int64_t>(1e6 / opt_.fps);
    controls.set(controls::FrameDurationLimits, Span<const int64_t, 2>({period_us, period_us}));
    const CameraControls manual{opt_.exposure_us, opt_.gain};
    if (manual.exposure_us || manual.gain) {
        if (auto problem = controls_problem(manual)) return fail(*problem);
        add_controls(controls, manual);
    }
    if (camera_->start(&controls) != 0) return fail("the camera did not start");
    started_ = true;
    for (auto& r : requests_)
        if (camera_->queueRequest(r.get()) != 0) return fail("a request could not be queued");
    last_frame_ns_ = monotonic_ns();
    log::info(describe() + ": streaming " + sc.pixelFormat.toString() + " with " + std::to_string(requests_.size()) +
              " buffers");
    return true;
}

void LibcameraSource::on_request_completed(libcamera::Request* request) {
    if (request->status() == libcamera::Request::RequestCancelled) return;
    {
        std::lock_guard<std::mutex> lock(mutex_);
        completed_.push_back(request);
    }
    cv_.notify_one();
}

void LibcameraSource::on_camera_removed(std::shared_ptr<libcamera::Camera> camera) {
    if (!camera_ || camera->id() != id_) return;
    {
        std::lock_guard<std::mutex> lock(mutex_);
        removed_ = true;
    }
    cv_.notify_one();
}

bool LibcameraSource::convert(libcamera::FrameBuffer* buffer, cv::Mat& out) const {
    const auto it = maps_.find(buffer);
    if (it == maps_.end() || buffer->metadata().status != libcamera::FrameMetadata::FrameSuccess) return false;
    const auto& plane = buffer->planes()[0];
    auto* data = static_cast<uint8_t*>(it->second.first) + plane.offset;
    const size_t stride = static_cast<size_t>(stride_);
    if (buffer->metadata().planes()[0].bytesused < stride * static_cast<size_t>(height_ - 1)) return false;
    if (pixel_format_ == libcamera::formats::RGB888.fourcc()) {
        cv::Mat(height_, width_, CV_8UC3, data, stride).copyTo(out);
    } else if (pixel_format_ == libcamera::formats::BGR888.fourcc()) {
        cv::cvtColor(cv::Mat(height_, width_, CV_8UC3, data, stride), out, cv::COLOR_RGB2BGR);
    } else {
        cv::cvtColor(cv::Mat(height_, width_, CV_8UC2, data, stride), out, cv::COLOR_YUV2BGR_YUYV);
    }
    return true;
}

ReadStatus LibcameraSource::read(Frame& frame) {
    if (!camera_ || !started_) return ReadStatus::Lost;
    libcamera::Request* request = nullptr;
    {
        std::unique_lock<std::mutex> lock(mutex_);
        cv_.wait_for(lock, std::chrono::milliseconds(200), [&] { return !completed_.empty() || removed_; });
        if (removed_) return ReadStatus::Lost;
        if (completed_.empty()) {
            // As rpicam-apps: a camera that has stopped completing requests is restarted.
            if (monotonic_ns() - last_frame_ns_ > static_cast<int64_t>(opt_.timeout_ms) * 1000000) {
                log::error(describe() + ": no frame for " + std::to_string(opt_.timeout_ms) + " ms; restarting it");
                return ReadStatus::Lost;
            }
            return ReadStatus::Timeout;
        }
        // Newest frame: older completed requests go straight back to the camera.
        while (completed_.size() > 1) {
            libcamera::Request* old = completed_.front();
            completed_.pop_front();
            old->reuse(libcamera::Request::ReuseBuffers);
            camera_->queueRequest(old);
            ++drops_;
        }
        request = completed_.front();
        completed_.pop_front();
    }
    last_frame_ns_ = monotonic_ns();
    libcamera::FrameBuffer* buffer = request->buffers().begin()->second;
    frame.index = next_index_++;
    // FrameMetadata::timestamp: the driver's CLOCK_MONOTONIC capture time, in ns.
    const uint64_t ts = buffer->metadata().timestamp;
    frame.time_s = ts ? static_cast<double>(ts) * 1e-9 : static_cast<double>(monotonic_ns()) * 1e-9;
    const bool ok = convert(buffer, frame.image);
    request->reuse(libcamera::Request::ReuseBuffers);
    // Controls are set on a request and stay in force from the frame it makes on.
    if (pending_) add_controls(request->controls(), *pending_), pending_.reset();
    if (camera_->queueRequest(request) != 0) return ReadStatus::Lost;
    return ok ? ReadStatus::Ok : ReadStatus::Corrupt;
}

std::optional<std::string> LibcameraSource::controls_problem(const CameraControls& c) const {
    const auto& info = camera_->controls();
    auto range = [&](const libcamera::ControlId& id, const char* key, double value,
                     auto as) -> std::optional<std::string> {
        const auto it = info.find(&id);
        if (it == info.end()) return describe() + ": the camera has no " + key + " control";
        const double lo = static_cast<double>(it->second.min().template get<decltype(as)>());
        const double hi = static_cast<double>(it->second.max().template get<decltype(as)>());
        if (hi > lo && (value < lo || value > hi))
            return describe() + ": " + key + " " + std::to_string(value) + " is outside the camera's range " +
                   std::to_string(lo) + " to " + std::to_string(hi);
        return std::nullopt;
    };
    if (c.exposure_us)
        if (auto why = range(libcamera::controls::ExposureTime, "exposure_us", *c.exposure_us, int32_t{})) return why;
    if (c.gain)
        if (auto why = range(libcamera::controls::AnalogueGain, "gain", *c.gain, float{})) return why;
    return std::nullopt;
}

void LibcameraSource::add_controls(libcamera::ControlList& list, const CameraControls& c) const {
    using namespace libcamera;
    // Manual values need the automatic loops off: one mode per control where libcamera has them (it says so with
    // its LIBCAMERA_HAS_ macros; 0.5 dropped AeEnable), AeEnable before (bookworm's 0.0.3).
#if defined(LIBCAMERA_HAS_LIBCAMERA_VENDOR_CONTROLS_EXPOSURE_TIME_MODE) || LIBCAMERA_VERSION_MAJOR > 0 || \
    LIBCAMERA_VERSION_MINOR >= 5
    if (c.exposure_us) list.set(controls::ExposureTimeMode, controls::ExposureTimeModeManual);
    if (c.gain) list.set(controls::AnalogueGainMode, controls::AnalogueGainModeManual);
#else
    if (c.exposure_us || c.gain) list.set(controls::AeEnable, false);
#endif
    if (c.exposure_us) list.set(controls::ExposureTime, static_cast<int32_t>(*c.exposure_us));
    if (c.gain) list.set(controls::AnalogueGain, static_cast<float>(*c.gain));
}

std::optional<std::string> LibcameraSource::check_controls(const CameraControls& c) {
    if (!camera_ || !started_) return describe() + ": the camera is not open now (fault camera_lost); try again when it is back";
    if (c.gain && !(*c.gain >= 1.0 && *c.gain <= 64.0)) return "gain: a libcamera camera takes an analogue gain, 1.0 to 64";
    return controls_problem(c);
}

std::optional<std::string> LibcameraSource::set_controls(const CameraControls& c) {
    if (auto why = check_controls(c)) return why;
    CameraControls next = pending_.value_or(CameraControls{});
    if (c.exposure_us) next.exposure_us = c.exposure_us, opt_.exposure_us = c.exposure_us;
    if (c.gain) next.gain = c.gain, opt_.gain = c.gain;
    pending_ = next;
    return std::nullopt;
}

}  // namespace ranged
