#include "capture/source_check.hpp"

#include <filesystem>
#include <vector>

#include <opencv2/core/utility.hpp>

#include "capture/libcamera_source.hpp"
#include "capture/v4l2_source.hpp"

namespace fs = std::filesystem;

namespace ranged {

namespace {

bool has_option(const std::string& spec, const std::string& key) {
    const size_t q = spec.find('?');
    if (q == std::string::npos) return false;
    const std::string query = "&" + spec.substr(q + 1);
    return query.find("&" + key + "=") != std::string::npos;
}

template <class Options>
void take_size(const std::string& spec, const Options& o, SourceCheck& out) {
    if (has_option(spec, "width") || has_option(spec, "height")) out.view_px = cv::Size(o.width_px, o.height_px);
}

void check_file(const std::string& path, SourceCheck& out) {
    std::error_code ec;
    if (path.find_first_of("*?[") != std::string::npos) {
        std::vector<cv::String> found;
        try {
            cv::glob(path, found, false);
        } catch (const cv::Exception&) {
            found.clear();
        }
        if (found.empty()) out.error = "file:" + path + ": no image matches the pattern";
        return;
    }
    // As FileSource::open takes them: a regular file, a FIFO carrying a stream, a device node.
    if (!fs::is_regular_file(path, ec) && !fs::is_fifo(path, ec) && !fs::is_character_file(path, ec))
        out.error = "file:" + path + (fs::exists(path, ec) ? ": not a file, a FIFO or a device" : ": no such file");
}

}  // namespace

SourceCheck check_source_uri(const std::string& uri) {
    SourceCheck out;
    auto starts = [&](const char* p) { return uri.rfind(p, 0) == 0; };
    if (starts("file:")) {
        check_file(uri.substr(5), out);
    } else if (starts("sbs:")) {
        out = check_source_uri(uri.substr(4));
        if (out.view_px) out.view_px->width /= 2;
    } else if (starts("v4l2:")) {
        V4l2Options o;
        if (!parse_v4l2_uri(uri.substr(5), o, out.error)) return out;
        take_size(uri.substr(5), o, out);
        std::error_code ec;
        if (!fs::exists(o.device, ec))
            out.not_present = o.device + ": no such device now";
        else if (!fs::is_character_file(o.device, ec))
            out.error = uri + ": " + o.device + " is not a device";
    } else if (starts("libcamera:")) {
        LibcameraOptions o;
        if (!parse_libcamera_uri(uri.substr(10), o, out.error)) return out;
        take_size(uri.substr(10), o, out);
#ifndef RANGED_HAVE_LIBCAMERA
        out.error = uri + ": this build has no libcamera (libcamera-dev was not found at build time)";
#endif
    } else {
        out.error = "\"" + uri + "\": unknown source; expected file:PATH, sbs:URI, v4l2:DEVICE or libcamera:INDEX";
    }
    return out;
}

}  // namespace ranged
