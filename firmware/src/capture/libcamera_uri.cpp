// The libcamera: URI, parsed in every build: the config checks read it on a board without libcamera too.
#include "capture/libcamera_source.hpp"
#include "capture/uri_options.hpp"

#include <cstdlib>

namespace ranged {

bool parse_libcamera_uri(const std::string& spec, LibcameraOptions& out, std::string& error) {
    const std::vector<UriOption> options = {
        int_option("width", 16, 8192, "an integer width in pixels, 16 to 8192", [&](int n) { out.width_px = n; }),
        int_option("height", 16, 8192, "an integer height in pixels, 16 to 8192", [&](int n) { out.height_px = n; }),
        int_option("fps", 1, 1000, "an integer frame rate, 1 to 1000", [&](int n) { out.fps = n; }),
        int_option("buffers", 2, 16, "a buffer count, 2 to 16", [&](int n) { out.buffers = n; }),
        int_option("timeout_ms", 50, 60000, "a timeout in milliseconds, 50 to 60000", [&](int n) { out.timeout_ms = n; }),
        int_option("exposure_us", 1, 10000000, "an exposure time in microseconds, 1 to 10000000",
                   [&](int n) { out.exposure_us = n; }),
        {"gain", "an analogue gain, 1.0 (unity) to 64",
         [&](const std::string& v) {
             // Digits with one optional fraction (1, 2.5), as the host tool's reader takes them.
             const size_t dot = v.find('.');
             const bool digits = !v.empty() && v.front() != '.' && v.back() != '.' &&
                                 v.find_first_not_of("0123456789.") == std::string::npos &&
                                 (dot == std::string::npos || v.find('.', dot + 1) == std::string::npos);
             if (!digits) return false;
             const double g = std::strtod(v.c_str(), nullptr);
             if (!(g >= 1.0 && g <= 64.0)) return false;
             out.gain = g;
             return true;
         }},
    };
    if (!parse_uri_options("libcamera", spec, options, out.camera, error)) return false;
    if (out.camera.empty()) {
        error = "libcamera:" + spec + ": no camera; expected libcamera:INDEX (0 = the first camera) or libcamera:ID";
        return false;
    }
    return true;
}

}  // namespace ranged
