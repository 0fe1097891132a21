// V4L2 streaming capture. The order of ioctls follows the V4L2 API's streaming I/O chapter: QUERYCAP,
// S_FMT, S_PARM, controls, REQBUFS, QUERYBUF + mmap, QBUF, STREAMON; DQBUF/QBUF per frame.
#include "capture/v4l2_source.hpp"
#include "capture/uri_options.hpp"

#include <fcntl.h>
#include <linux/videodev2.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <sstream>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "common/log.hpp"

namespace ranged {

namespace {

int xioctl(int fd, unsigned long request, void* arg) {
    int r;
    do r = ioctl(fd, request, arg);
    while (r == -1 && errno == EINTR);
    return r;
}

// Four characters, as v4l2-ctl prints them; bit 31 marks a big-endian variant.
std::string fourcc_name(uint32_t f) {
    std::string s;
    for (int i = 0; i < 4; ++i) {
        const char c = static_cast<char>((f >> (8 * i)) & 0x7f);
        s += (c >= 0x20 && c < 0x7f) ? c : '?';
    }
    while (!s.empty() && s.back() == ' ') s.pop_back();
    return (f & (1u << 31)) ? s + "-BE" : s;
}

uint32_t fourcc_of(const std::string& name) {
    if (name == "MJPG") return V4L2_PIX_FMT_MJPEG;
    if (name == "YUYV") return V4L2_PIX_FMT_YUYV;
    if (name == "GREY") return V4L2_PIX_FMT_GREY;
    if (name == "BGR3") return V4L2_PIX_FMT_BGR24;
    return 0;
}

// A lost device: the driver says the device is gone, or the node was removed under us.
bool is_lost_errno(int e) { return e == ENODEV || e == ENXIO || e == EIO || e == EBADF; }

}  // namespace

bool parse_v4l2_uri(const std::string& spec, V4l2Options& out, std::string& error) {
    const std::vector<UriOption> options = {
        int_option("width", 16, 8192, "an integer width in pixels, 16 to 8192", [&](int n) { out.width_px = n; }),
        int_option("height", 16, 8192, "an integer height in pixels, 16 to 8192", [&](int n) { out.height_px = n; }),
        int_option("fps", 1, 1000, "an integer frame rate, 1 to 1000", [&](int n) { out.fps = n; }),
        {"format", "auto, MJPG, YUYV, GREY or BGR3",
         [&](const std::string& v) {
             if (v != "auto" && !fourcc_of(v)) return false;
             out.format = v;
             return true;
         }},
        int_option("exposure_us", 1, 10000000, "an exposure time in microseconds, 1 to 10000000",
                   [&](int n) { out.exposure_us = n; }),
        int_option("gain", 0, 1000000, "a gain in the driver's units, 0 or more", [&](int n) { out.gain = n; }),
        int_option("buffers", 2, 8, "a buffer count, 2 to 8", [&](int n) { out.buffers = n; }),
    };
    if (!parse_uri_options("v4l2", spec, options, out.device, error)) return false;
    if (out.device.empty()) {
        error = "v4l2:" + spec + ": no device; expected v4l2:/dev/videoN, v4l2:/dev/v4l/by-id/NAME or v4l2:N";
        return false;
    }
    if (out.device.find_first_not_of("0123456789") == std::string::npos) out.device = "/dev/video" + out.device;
    return true;
}

V4l2Source::~V4l2Source() { close(); }

std::string V4l2Source::describe() const {
    std::ostringstream os;
    os << "v4l2:" << opt_.device;
    if (fd_ >= 0) os << " (" << width_ << "x" << height_ << " " << fourcc_name(pixelformat_) << " " << fps_ << " fps)";
    return os.str();
}

void V4l2Source::close() {
    if (fd_ < 0) return;
    v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    xioctl(fd_, VIDIOC_STREAMOFF, &type);
    for (auto& b : buffers_)
        if (b.start) munmap(b.start, b.length);
    buffers_.clear();
    ::close(fd_);
    fd_ = -1;
}

bool V4l2Source::check_control(uint32_t id, const char* name, int64_t value, std::string& error) {
    v4l2_queryctrl qc{};
    qc.id = id;
    if (xioctl(fd_, VIDIOC_QUERYCTRL, &qc) != 0 || (qc.flags & V4L2_CTRL_FLAG_DISABLED)) {
        error = opt_.device + ": the camera has no " + name + " control";
        return false;
    }
    if (value < qc.minimum || value > qc.maximum) {
        error = opt_.device + ": " + name + " " + std::to_string(value) + " is outside the camera's range " +
                std::to_string(qc.minimum) + " to " + std::to_string(qc.maximum);
        return false;
    }
    return true;
}

bool V4l2Source::set_control(uint32_t id, const char* name, int64_t value, std::string& error) {
    if (!check_control(id, name, value, error)) return false;
    v4l2_control c{};
    c.id = id;
    c.value = static_cast<int32_t>(value);
    if (xioctl(fd_, VIDIOC_S_CTRL, &c) != 0) {
        error = opt_.device + ": setting " + name + " failed: " + std::strerror(errno);
        return false;
    }
    return true;
}

bool V4l2Source::apply_exposure_and_gain(std::string& error) {
    if (opt_.exposure_us) {
        // V4L2_CID_EXPOSURE_ABSOLUTE is in units of 100 us.
        if (!set_control(V4L2_CID_EXPOSURE_AUTO, "exposure_auto", V4L2_EXPOSURE_MANUAL, error) ||
            !set_control(V4L2_CID_EXPOSURE_ABSOLUTE, "exposure_absolute", std::max(1, *opt_.exposure_us / 100), error))
            return false;
    }
    if (opt_.gain) {
        v4l2_queryctrl qc{};
        qc.id = V4L2_CID_AUTOGAIN;
        if (xioctl(fd_, VIDIOC_QUERYCTRL, &qc) == 0 && !(qc.flags & V4L2_CTRL_FLAG_DISABLED) &&
            !set_control(V4L2_CID_AUTOGAIN, "autogain", 0, error))
            return false;
        if (!set_control(V4L2_CID_GAIN, "gain", *opt_.gain, error)) return false;
    }
    return true;
}

std::optional<std::string> V4l2Source::check_controls(const CameraControls& c) {
    if (fd_ < 0) return opt_.device + ": the camera is not open now (fault camera_lost); try again when it is back";
    if (c.gain && (*c.gain != std::floor(*c.gain) || *c.gain < 0 || *c.gain > 1e6))
        return "gain: a V4L2 camera takes a whole number in the driver's units, 0 to 1000000";
    if (c.exposure_us && (*c.exposure_us < 1 || *c.exposure_us > 10000000)) return "exposure_us: 1 to 10000000";
    // Every control checked before any is set: exposure switched to manual and then a gain refused would
    // leave the camera other than the daemon says.
    std::string error;
    if (c.exposure_us && (!check_control(V4L2_CID_EXPOSURE_AUTO, "exposure_auto", V4L2_EXPOSURE_MANUAL, error) ||
                          !check_control(V4L2_CID_EXPOSURE_ABSOLUTE, "exposure_absolute",
                                         std::max(1, *c.exposure_us / 100), error)))
        return error;
    if (c.gain && !check_control(V4L2_CID_GAIN, "gain", static_cast<int64_t>(*c.gain), error)) return error;
    return std::nullopt;
}

std::optional<std::string> V4l2Source::set_controls(const CameraControls& c) {
    if (auto why = check_controls(c)) return why;
    V4l2Options before = opt_;
    if (c.exposure_us) opt_.exposure_us = c.exposure_us;
    if (c.gain) opt_.gain = static_cast<int>(*c.gain);
    std::string error;
    // Only what was asked for is set now; both are kept for a re-open.
    V4l2Options asked = opt_;
    if (!c.exposure_us) opt_.exposure_us.reset();
    if (!c.gain) opt_.gain.reset();
    const bool ok = apply_exposure_and_gain(error);
    opt_ = ok ? asked : before;
    if (!ok) return error;
    return std::nullopt;
}

bool V4l2Source::open(std::string& error) {
    close();
    fd_ = ::open(opt_.device.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
    // No node (a USB camera not enumerated yet, unplugged) or a node without its device: the camera is not
    // there. Anything else (permission, not a V4L2 device, what it cannot do) is a refusal.
    absent_ = fd_ < 0 && (errno == ENOENT || errno == ENODEV || errno == ENXIO);
    if (fd_ < 0) {
        error = opt_.device + ": cannot open: " + std::strerror(errno);
        return false;
    }
    auto fail = [&](const std::string& why) {
        error = opt_.device + ": " + why;
        close();
        return false;
    };
    v4l2_capability cap{};
    if (xioctl(fd_, VIDIOC_QUERYCAP, &cap) != 0) return fail(std::string("not a V4L2 device: ") + std::strerror(errno));
    const uint32_t caps = (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
    if (!(caps & V4L2_CAP_VIDEO_CAPTURE)) return fail("not a video capture device (a metadata or output node?)");
    if (!(caps & V4L2_CAP_STREAMING)) return fail("the driver does not support streaming I/O");

    // Formats the camera offers, in its order.
    std::vector<uint32_t> offered;
    for (v4l2_fmtdesc d{};; ++d.index) {
        d.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
        if (xioctl(fd_, VIDIOC_ENUM_FMT, &d) != 0) break;
        offered.push_back(d.pixelformat);
    }
    auto has = [&](uint32_t f) { return std::find(offered.begin(), offered.end(), f) != offered.end(); };
    std::string offered_names;
    for (uint32_t f : offered) offered_names += (offered_names.empty() ? "" : ", ") + fourcc_name(f);
    uint32_t want = 0;
    if (opt_.format != "auto") {
        want = fourcc_of(opt_.format);
        if (!has(want)) return fail("format " + opt_.format + " is not offered; the camera has " + offered_names);
    } else {
        // Uncompressed first (no decode time, no compression artefacts on the edges we measure);
        // MJPG where USB bandwidth rules YUYV out is chosen with format=MJPG.
        for (uint32_t f : {V4L2_PIX_FMT_YUYV, V4L2_PIX_FMT_MJPEG, V4L2_PIX_FMT_GREY, V4L2_PIX_FMT_BGR24})
            if (has(f)) {
                want = f;
                break;
            }
        if (!want) return fail("none of YUYV, MJPG, GREY, BGR3 is offered; the camera has " + offered_names);
    }

    v4l2_format fmt{};
    fmt.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    fmt.fmt.pix.width = static_cast<uint32_t>(opt_.width_px);
    fmt.fmt.pix.height = static_cast<uint32_t>(opt_.height_px);
    fmt.fmt.pix.pixelformat = want;
    fmt.fmt.pix.field = V4L2_FIELD_NONE;
    if (xioctl(fd_, VIDIOC_S_FMT, &fmt) != 0) return fail(std::string("VIDIOC_S_FMT failed: ") + std::strerror(errno));
    if (fmt.fmt.pix.pixelformat != want)
        return fail("asked for " + fourcc_name(want) + ", the driver gave " + fourcc_name(fmt.fmt.pix.pixelformat));
    if (static_cast<int>(fmt.fmt.pix.width) != opt_.width_px || static_cast<int>(fmt.fmt.pix.height) != opt_.height_px) {
        // A calibration is only valid at its own size, so a silently different size is refused.
        std::string sizes;
        for (v4l2_frmsizeenum s{};; ++s.index) {
            s.pixel_format = want;
            if (xioctl(fd_, VIDIOC_ENUM_FRAMESIZES, &s) != 0) break;
            if (s.type != V4L2_FRMSIZE_TYPE_DISCRETE) {
                sizes = "any size in steps";
                break;
            }
            sizes += (sizes.empty() ? "" : ", ") + std::to_string(s.discrete.width) + "x" + std::to_string(s.discrete.height);
        }
        return fail("size " + std::to_string(opt_.width_px) + "x" + std::to_string(opt_.height_px) + " is not offered in " +
                    fourcc_name(want) + " (the driver chose " + std::to_string(fmt.fmt.pix.width) + "x" +
                    std::to_string(fmt.fmt.pix.height) + "; offered: " + sizes + ")");
    }
    pixelformat_ = want;
    width_ = static_cast<int>(fmt.fmt.pix.width);
    height_ = static_cast<int>(fmt.fmt.pix.height);
    stride_ = static_cast<int>(fmt.fmt.pix.bytesperline);

    v4l2_streamparm parm{};
    parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    parm.parm.capture.timeperframe.numerator = 1000;
    parm.parm.capture.timeperframe.denominator = static_cast<uint32_t>(opt_.fps * 1000.0);
    fps_ = opt_.fps;
    if (xioctl(fd_, VIDIOC_S_PARM, &parm) == 0 && parm.parm.capture.timeperframe.numerator > 0) {
        fps_ = static_cast<double>(parm.parm.capture.timeperframe.denominator) / parm.parm.capture.timeperframe.numerator;
        if (std::abs(fps_ - opt_.fps) > 0.5)
            log::warn(opt_.device + ": asked for " + std::to_string(opt_.fps) + " fps, the camera runs at " +
                      std::to_string(fps_) + " fps");
    }

    if (!apply_exposure_and_gain(error)) {
        close();
        return false;
    }

    v4l2_requestbuffers req{};
    req.count = static_cast<uint32_t>(opt_.buffers);
    req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    req.memory = V4L2_MEMORY_MMAP;
    if (xioctl(fd_, VIDIOC_REQBUFS, &req) != 0) return fail(std::string("VIDIOC_REQBUFS failed: ") + std::strerror(errno));
    if (req.count < 2) return fail("the driver gave " + std::to_string(req.count) + " buffer(s); at least 2 are needed");
    for (uint32_t i = 0; i < req.count; ++i) {
        v4l2_buffer b{};
        b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
        b.memory = V4L2_MEMORY_MMAP;
        b.index = i;
        if (xioctl(fd_, VIDIOC_QUERYBUF, &b) != 0) return fail(std::string("VIDIOC_QUERYBUF failed: ") + std::strerror(errno));
        void* p = mmap(nullptr, b.length, PROT_READ | PROT_WRITE, MAP_SHARED, fd_, b.m.offset);
        if (p == MAP_FAILED) return fail(std::string("mmap failed: ") + std::strerror(errno));
        buffers_.push_back({p, b.length});
        if (xioctl(fd_, VIDIOC_QBUF, &b) != 0) return fail(std::string("VIDIOC_QBUF failed: ") + std::strerror(errno));
    }
    v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (xioctl(fd_, VIDIOC_STREAMON, &type) != 0) return fail(std::string("VIDIOC_STREAMON failed: ") + std::strerror(errno));
    log::info(describe() + ": streaming with " + std::to_string(buffers_.size()) + " buffers");
    return true;
}

bool V4l2Source::decode(const uint8_t* data, size_t bytes, cv::Mat& out) const {
    switch (pixelformat_) {
        case V4L2_PIX_FMT_MJPEG: {
            if (bytes == 0) return false;
            const cv::Mat raw(1, static_cast<int>(bytes), CV_8UC1, const_cast<uint8_t*>(data));
            out = cv::imdecode(raw, cv::IMREAD_COLOR);
            return !out.empty() && out.cols == width_ && out.rows == height_;
        }
        case V4L2_PIX_FMT_YUYV: {
            if (bytes < static_cast<size_t>(stride_) * static_cast<size_t>(height_)) return false;
            const cv::Mat yuyv(height_, width_, CV_8UC2, const_cast<uint8_t*>(data), static_cast<size_t>(stride_));
            cv::cvtColor(yuyv, out, cv::COLOR_YUV2BGR_YUYV);
            return true;
        }
        case V4L2_PIX_FMT_BGR24: {  // OpenCV's own order (v4l2loopback fed by a recording, some USB cameras)
            if (bytes < static_cast<size_t>(stride_) * static_cast<size_t>(height_)) return false;
            cv::Mat(height_, width_, CV_8UC3, const_cast<uint8_t*>(data), static_cast<size_t>(stride_)).copyTo(out);
            return true;
        }
        case V4L2_PIX_FMT_GREY: {
            if (bytes < static_cast<size_t>(stride_) * static_cast<size_t>(height_)) return false;
            const cv::Mat grey(height_, width_, CV_8UC1, const_cast<uint8_t*>(data), static_cast<size_t>(stride_));
            cv::cvtColor(grey, out, cv::COLOR_GRAY2BGR);
            return true;
        }
        default:
            return false;
    }
}

ReadStatus V4l2Source::read(Frame& frame) {
    if (fd_ < 0) return ReadStatus::Lost;
    pollfd p{fd_, POLLIN, 0};
    // A bounded wait, so the capture thread can see a stop request; a silent camera shows up as the
    // frame loop's stale_frames fault.
    const int r = poll(&p, 1, 200);
    if (r < 0) return errno == EINTR ? ReadStatus::Timeout : ReadStatus::Lost;
    if (r == 0) return ReadStatus::Timeout;
    if (p.revents & (POLLERR | POLLHUP | POLLNVAL)) return ReadStatus::Lost;

    v4l2_buffer b{};
    b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    b.memory = V4L2_MEMORY_MMAP;
    if (xioctl(fd_, VIDIOC_DQBUF, &b) != 0) {
        if (errno == EAGAIN) return ReadStatus::Timeout;
        return is_lost_errno(errno) ? ReadStatus::Lost : ReadStatus::Corrupt;
    }
    // Newest frame: if the driver has filled more buffers while we were busy, give the older back.
    for (;;) {
        v4l2_buffer newer{};
        newer.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
        newer.memory = V4L2_MEMORY_MMAP;
        if (xioctl(fd_, VIDIOC_DQBUF, &newer) != 0) break;
        xioctl(fd_, VIDIOC_QBUF, &b);
        b = newer;
        ++driver_drops_;
    }
    frame.index = next_index_++;
    // Driver timestamps are CLOCK_MONOTONIC (V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC), the clock of arrival_ns.
    if ((b.flags & V4L2_BUF_FLAG_TIMESTAMP_MASK) == V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC)
        frame.time_s = static_cast<double>(b.timestamp.tv_sec) + static_cast<double>(b.timestamp.tv_usec) * 1e-6;
    else
        frame.time_s = static_cast<double>(monotonic_ns()) * 1e-9;
    const bool ok = !(b.flags & V4L2_BUF_FLAG_ERROR) && b.index < buffers_.size() &&
                    decode(static_cast<const uint8_t*>(buffers_[b.index].start), b.bytesused, frame.image);
    // The image was converted into frame.image (its own memory), so the buffer can go back at once.
    if (xioctl(fd_, VIDIOC_QBUF, &b) != 0 && is_lost_errno(errno)) return ReadStatus::Lost;
    return ok ? ReadStatus::Ok : ReadStatus::Corrupt;
}

}  // namespace ranged
