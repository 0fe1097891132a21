// Numbers as the log and the banner print them: fixed decimals, sizes as WxH.
#pragma once

#include <cstdio>
#include <string>

namespace ranged {

inline std::string fixed(double x, int digits) {
    char b[32];
    std::snprintf(b, sizeof b, "%.*f", digits, x);
    return b;
}

// The shortest form (%g): 0.05, 16, 2.5.
inline std::string shortest(double x) {
    char b[32];
    std::snprintf(b, sizeof b, "%g", x);
    return b;
}

inline std::string size_text(int width, int height) { return std::to_string(width) + "x" + std::to_string(height); }
// Any size with width and height (cv::Size), without this header needing OpenCV.
template <class Size>
std::string size_text(const Size& s) {
    return size_text(s.width, s.height);
}

}  // namespace ranged
