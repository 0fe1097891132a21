// The libcamera: URI, parsed in every build: the config checks read it on a board without libcamera too.
#include "capture/libcamera_source.hpp"
#include "capture/uri_options.hpp"

namespace ranged {

bool parse_libcamera_uri(const std::string& spec, LibcameraOptions& out, std::string& error) {
    const std::vector<UriOption> options = {
        int_option("width", 16, 8192, "an integer width in pixels, 16 to 8192", [&](int n) { out.width_px = n; }),
        int_option("height", 16, 8192, "an integer height in pixels, 16 to 8192", [&](int n) { out.height_px = n; }),
        int_option("fps", 1, 1000, "an integer frame rate, 1 to 1000", [&](int n) { out.fps = n; }),
        int_option("buffers", 2, 16, "a buffer count, 2 to 16", [&](int n) { out.buffers = n; }),
        int_option("timeout_ms", 50, 60000, "a timeout in milliseconds, 50 to 60000", [&](int n) { out.timeout_ms = n; }),
    };
    if (!parse_uri_options("libcamera", spec, options, out.camera, error)) return false;
    if (out.camera.empty()) {
        error = "libcamera:" + spec + ": no camera; expected libcamera:INDEX (0 = the first camera) or libcamera:ID";
        return false;
    }
    return true;
}

}  // namespace ranged
