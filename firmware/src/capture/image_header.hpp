// An image file's size from its header, read by its content (not its name) before anything is decoded:
// OpenCV reads its own pixel limit from the environment when the library loads, so a configured limit has
// to be applied here.
#pragma once

#include <optional>
#include <string>

#include <opencv2/core.hpp>

namespace ranged {

// Width and height for PNG, JPEG, BMP, PNM (PBM, PGM, PPM) and WebP; nullopt for another format or a header
// that cannot be read (the decoder then has its say, and the size is checked after decoding).
std::optional<cv::Size> image_header_size(const std::string& path);

}  // namespace ranged
