// V4L2 cameras, found the way udev names them: /dev/video* nodes that capture video, with the stable
// /dev/v4l/by-id and by-path links udev makes for them (the README's advice: a config names a camera by
// its by-id link, which survives re-plugging and a different probe order).
#include "capture/camera_list.hpp"

#include <fcntl.h>
#include <linux/videodev2.h>
#include <sys/ioctl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <sstream>

namespace ranged {

namespace {

namespace fs = std::filesystem;

int xioctl(int fd, unsigned long request, void* arg) {
    int r;
    do r = ioctl(fd, request, arg);
    while (r == -1 && errno == EINTR);
    return r;
}

// As v4l2-ctl prints it: the four characters, a big-endian variant (bit 31) as "Y16 -BE".
std::string fourcc(uint32_t f) {
    std::string s;
    for (int i = 0; i < 4; ++i) {
        const char c = static_cast<char>((f >> (8 * i)) & 0x7f);
        s += (c >= 0x20 && c < 0x7f) ? c : '?';
    }
    if (f & (1u << 31)) return s + "-BE";
    while (!s.empty() && s.back() == ' ') s.pop_back();
    return s;
}

std::string cstr(const unsigned char* s, size_t n) {
    return std::string(reinterpret_cast<const char*>(s), strnlen(reinterpret_cast<const char*>(s), n));
}

// /dev/videoN in N's order (video10 after video9), not the directory's.
std::vector<std::string> video_nodes() {
    std::vector<std::pair<long, std::string>> found;
    std::error_code ec;
    for (auto it = fs::directory_iterator("/dev", ec); !ec && it != fs::directory_iterator(); it.increment(ec)) {
        const std::string name = it->path().filename().string();
        if (name.rfind("video", 0) != 0 || name.size() == 5) continue;
        const std::string digits = name.substr(5);
        if (digits.find_first_not_of("0123456789") != std::string::npos || digits.size() > 6) continue;
        found.emplace_back(std::stol(digits), it->path().string());
    }
    std::sort(found.begin(), found.end());
    std::vector<std::string> out;
    for (auto& f : found) out.push_back(f.second);
    return out;
}

// The links in DIR that resolve to NODE.
std::vector<std::string> links_to(const std::string& dir, const std::string& node) {
    std::vector<std::string> out;
    std::error_code ec;
    const fs::path target = fs::canonical(node, ec);
    if (ec) return out;
    for (auto it = fs::directory_iterator(dir, ec); !ec && it != fs::directory_iterator(); it.increment(ec)) {
        std::error_code ec2;
        if (fs::canonical(it->path(), ec2) == target && !ec2) out.push_back(it->path().string());
    }
    std::sort(out.begin(), out.end());
    return out;
}

nlohmann::ordered_json frame_rates(int fd, uint32_t format, uint32_t w, uint32_t h) {
    nlohmann::ordered_json fps = nlohmann::ordered_json::array();
    for (v4l2_frmivalenum iv{};; ++iv.index) {
        iv.pixel_format = format;
        iv.width = w;
        iv.height = h;
        if (xioctl(fd, VIDIOC_ENUM_FRAMEINTERVALS, &iv) != 0) break;
        if (iv.type == V4L2_FRMIVAL_TYPE_DISCRETE) {
            if (iv.discrete.numerator > 0)
                fps.push_back(std::round(1000.0 * iv.discrete.denominator / iv.discrete.numerator) / 1000.0);
        } else {
            // A range: its fastest and slowest rate (the interval's shortest and longest).
            const auto& s = iv.stepwise;
            nlohmann::ordered_json r;
            if (s.min.numerator > 0) r["max"] = std::round(1000.0 * s.min.denominator / s.min.numerator) / 1000.0;
            if (s.max.numerator > 0) r["min"] = std::round(1000.0 * s.max.denominator / s.max.numerator) / 1000.0;
            fps.push_back(r);
            break;
        }
    }
    return fps;
}

nlohmann::ordered_json formats_of(int fd) {
    nlohmann::ordered_json formats = nlohmann::ordered_json::array();
    for (v4l2_fmtdesc d{};; ++d.index) {
        d.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
        if (xioctl(fd, VIDIOC_ENUM_FMT, &d) != 0) break;
        nlohmann::ordered_json f{{"fourcc", fourcc(d.pixelformat)}, {"description", cstr(d.description, sizeof d.description)}};
        nlohmann::ordered_json sizes = nlohmann::ordered_json::array();
        for (v4l2_frmsizeenum s{};; ++s.index) {
            s.pixel_format = d.pixelformat;
            if (xioctl(fd, VIDIOC_ENUM_FRAMESIZES, &s) != 0) break;
            if (s.type == V4L2_FRMSIZE_TYPE_DISCRETE) {
                sizes.push_back({{"width", s.discrete.width},
                                 {"height", s.discrete.height},
                                 {"fps", frame_rates(fd, d.pixelformat, s.discrete.width, s.discrete.height)}});
            } else {
                const auto& w = s.stepwise;
                f["size_range"] = {{"min_width", w.min_width}, {"max_width", w.max_width}, {"step_width", w.step_width},
                                   {"min_height", w.min_height}, {"max_height", w.max_height},
                                   {"step_height", w.step_height}};
                break;
            }
        }
        f["sizes"] = sizes;
        formats.push_back(f);
    }
    return formats;
}

nlohmann::ordered_json controls_of(int fd) {
    nlohmann::ordered_json controls = nlohmann::ordered_json::array();
    v4l2_queryctrl qc{};
    qc.id = V4L2_CTRL_FLAG_NEXT_CTRL;
    while (xioctl(fd, VIDIOC_QUERYCTRL, &qc) == 0) {
        const uint32_t id = qc.id;
        qc.id |= V4L2_CTRL_FLAG_NEXT_CTRL;
        if (qc.type == V4L2_CTRL_TYPE_CTRL_CLASS || (qc.flags & V4L2_CTRL_FLAG_DISABLED)) continue;
        const char* type = qc.type == V4L2_CTRL_TYPE_INTEGER   ? "int"
                           : qc.type == V4L2_CTRL_TYPE_BOOLEAN ? "bool"
                           : qc.type == V4L2_CTRL_TYPE_MENU    ? "menu"
                           : qc.type == V4L2_CTRL_TYPE_BUTTON  ? "button"
                           : qc.type == V4L2_CTRL_TYPE_INTEGER64 ? "int64"
                           : qc.type == V4L2_CTRL_TYPE_INTEGER_MENU ? "intmenu"
                                                                     : "other";
        nlohmann::ordered_json c{{"name", cstr(qc.name, sizeof qc.name)}, {"id", id}, {"type", type}};
        if (qc.type != V4L2_CTRL_TYPE_BUTTON) {
            c["min"] = qc.minimum;
            c["max"] = qc.maximum;
            c["step"] = qc.step;
            c["default"] = qc.default_value;
            v4l2_control v{};
            v.id = id;
            if (!(qc.flags & V4L2_CTRL_FLAG_WRITE_ONLY) && xioctl(fd, VIDIOC_G_CTRL, &v) == 0) c["value"] = v.value;
        }
        if (qc.flags & V4L2_CTRL_FLAG_READ_ONLY) c["read_only"] = true;
        if (qc.flags & V4L2_CTRL_FLAG_INACTIVE) c["inactive"] = true;
        controls.push_back(c);
    }
    return controls;
}

// The URI a config would use: the by-id link where udev made one, the node otherwise, with a size the camera
// offers in the format the source prefers: 640x480 (the size the README's examples and budgets use) where it
// is offered, else the first size the driver lists.
std::string uri_for(const nlohmann::ordered_json& cam) {
    std::string dev = cam["device"].get<std::string>();
    if (!cam["by_id"].empty()) dev = cam["by_id"][0].get<std::string>();
    else if (!cam["by_path"].empty()) dev = cam["by_path"][0].get<std::string>();
    std::string uri = "v4l2:" + dev;
    for (const char* want : {"YUYV", "MJPG", "GREY", "BGR3"}) {
        for (const auto& f : cam["formats"]) {
            if (f["fourcc"] != want || f["sizes"].empty()) continue;
            const nlohmann::ordered_json* pick = &f["sizes"][0];
            for (const auto& s : f["sizes"])
                if (s["width"] == 640 && s["height"] == 480) pick = &s;
            const auto& s = *pick;
            uri += "?width=" + std::to_string(s["width"].get<unsigned>()) +
                   "&height=" + std::to_string(s["height"].get<unsigned>());
            if (!s["fps"].empty() && s["fps"][0].is_number())
                uri += "&fps=" + std::to_string(static_cast<int>(std::lround(s["fps"][0].get<double>())));
            if (std::string(want) != "YUYV") uri += std::string("&format=") + want;
            return uri;
        }
    }
    return uri;
}

nlohmann::ordered_json list_v4l2() {
    nlohmann::ordered_json out = nlohmann::ordered_json::array();
    for (const std::string& node : video_nodes()) {
        nlohmann::ordered_json cam{{"device", node}};
        cam["by_id"] = links_to("/dev/v4l/by-id", node);
        cam["by_path"] = links_to("/dev/v4l/by-path", node);
        // Non-blocking and without streaming: listing never waits for a camera nor takes it from a reader.
        const int fd = ::open(node.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
        if (fd < 0) {
            cam["error"] = std::string("cannot open: ") + std::strerror(errno);
            out.push_back(cam);
            continue;
        }
        v4l2_capability cap{};
        if (xioctl(fd, VIDIOC_QUERYCAP, &cap) != 0) {
            cam["error"] = std::string("not a V4L2 device: ") + std::strerror(errno);
            ::close(fd);
            out.push_back(cam);
            continue;
        }
        const uint32_t caps = (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
        // Metadata and output nodes (a UVC camera has one of each beside its capture node) are not cameras.
        if (!(caps & V4L2_CAP_VIDEO_CAPTURE)) {
            ::close(fd);
            continue;
        }
        cam["driver"] = cstr(cap.driver, sizeof cap.driver);
        cam["card"] = cstr(cap.card, sizeof cap.card);
        cam["bus_info"] = cstr(cap.bus_info, sizeof cap.bus_info);
        cam["streaming"] = (caps & V4L2_CAP_STREAMING) != 0;
        cam["formats"] = formats_of(fd);
        cam["controls"] = controls_of(fd);
        ::close(fd);
        // A media-controller node (a Pi's unicam or CFE, vimc) gives images only once its pipeline is set up:
        // libcamera does that, so the camera is named by its libcamera: URI, not this node.
        if (caps & V4L2_CAP_IO_MC) {
            cam["media_controller"] = true;
            cam["uri"] = "";
            cam["note"] = "a media-controller node: use the libcamera: URI below";
        } else {
            cam["uri"] = uri_for(cam);
        }
        out.push_back(cam);
    }
    return out;
}

}  // namespace

#ifndef RANGED_HAVE_LIBCAMERA
nlohmann::ordered_json list_libcamera_cameras() {
    return {{"available", false}, {"cameras", nlohmann::ordered_json::array()},
            {"note", "this build has no libcamera (libcamera: sources are refused)"}};
}
#endif

nlohmann::ordered_json list_cameras() { return {{"v4l2", list_v4l2()}, {"libcamera", list_libcamera_cameras()}}; }

std::string format_camera_list(const nlohmann::ordered_json& list) {
    std::ostringstream os;
    const auto& v4l2 = list["v4l2"];
    const auto& lc = list["libcamera"];
    os << "V4L2: " << v4l2.size() << " capture node(s)\n";
    for (const auto& c : v4l2) {
        os << "  " << c["device"].get<std::string>();
        if (c.contains("error")) {
            os << ": " << c["error"].get<std::string>() << "\n";
            continue;
        }
        os << ": " << c["card"].get<std::string>() << " (" << c["driver"].get<std::string>() << ", "
           << c["bus_info"].get<std::string>() << ")\n";
        if (c.contains("note")) os << "    " << c["note"].get<std::string>() << "\n";
        else os << "    uri: " << c["uri"].get<std::string>() << "\n";
        for (const auto& l : c["by_id"]) os << "    by-id: " << l.get<std::string>() << "\n";
        for (const auto& l : c["by_path"]) os << "    by-path: " << l.get<std::string>() << "\n";
        for (const auto& f : c["formats"]) {
            os << "    " << f["fourcc"].get<std::string>() << ":";
            if (f.contains("size_range")) {
                const auto& r = f["size_range"];
                os << " " << r["min_width"] << "x" << r["min_height"] << " to " << r["max_width"] << "x"
                   << r["max_height"];
            }
            for (const auto& s : f["sizes"]) {
                os << " " << s["width"] << "x" << s["height"];
                if (!s["fps"].empty() && s["fps"][0].is_number()) {
                    os << "@";
                    for (size_t k = 0; k < s["fps"].size(); ++k) os << (k ? "/" : "") << s["fps"][k].get<double>();
                }
            }
            os << "\n";
        }
        if (!c["controls"].empty()) {
            os << "    controls:";
            for (const auto& k : c["controls"]) os << " " << k["name"].get<std::string>() << ";";
            os << "\n";
        }
    }
    if (!lc["available"].get<bool>()) {
        os << "libcamera: " << lc["note"].get<std::string>() << "\n";
    } else {
        os << "libcamera: " << lc["cameras"].size() << " camera(s)\n";
        for (const auto& c : lc["cameras"]) {
            os << "  " << c["uri"].get<std::string>() << ": " << c["model"].get<std::string>();
            if (c.contains("location")) os << " (" << c["location"].get<std::string>() << ")";
            os << "\n";
            for (const auto& f : c["formats"]) {
                os << "    " << f["pixel_format"].get<std::string>() << ":";
                for (const auto& s : f["sizes"]) os << " " << s["width"] << "x" << s["height"];
                os << "\n";
            }
        }
    }
    return os.str();
}

}  // namespace ranged
