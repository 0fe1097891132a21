#include "capture/image_header.hpp"

#include <cctype>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <vector>

namespace ranged {

namespace {

uint32_t be32(const uint8_t* p) { return (uint32_t{p[0]} << 24) | (uint32_t{p[1]} << 16) | (uint32_t{p[2]} << 8) | p[3]; }
uint16_t be16(const uint8_t* p) { return static_cast<uint16_t>((p[0] << 8) | p[1]); }
uint32_t le32(const uint8_t* p) { return uint32_t{p[0]} | (uint32_t{p[1]} << 8) | (uint32_t{p[2]} << 16) | (uint32_t{p[3]} << 24); }
uint32_t le24(const uint8_t* p) { return uint32_t{p[0]} | (uint32_t{p[1]} << 8) | (uint32_t{p[2]} << 16); }

std::optional<cv::Size> size_of(int64_t w, int64_t h) {
    if (w <= 0 || h <= 0 || w > (1 << 30) || h > (1 << 30)) return std::nullopt;
    return cv::Size(static_cast<int>(w), static_cast<int>(h));
}

// JPEG: the segments up to the first start-of-frame marker (SOF0..SOF15 but DHT, JPG and DAC), whose
// height and width follow its precision byte. An EXIF block before it may be up to 64 KB.
std::optional<cv::Size> jpeg_size(std::ifstream& in) {
    in.seekg(2);
    uint8_t m[4];
    for (int segments = 0; segments < 512 && in.read(reinterpret_cast<char*>(m), 4); ++segments) {
        if (m[0] != 0xFF) return std::nullopt;
        const uint8_t marker = m[1];
        const uint16_t len = be16(m + 2);
        if (len < 2) return std::nullopt;
        if (marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 && marker != 0xC8 && marker != 0xCC) {
            uint8_t sof[5];
            if (!in.read(reinterpret_cast<char*>(sof), 5)) return std::nullopt;
            return size_of(be16(sof + 3), be16(sof + 1));
        }
        in.seekg(len - 2, std::ios::cur);
    }
    return std::nullopt;
}

// PNM: "P1".."P6", then width and height as text, with comments (#...) between.
std::optional<cv::Size> pnm_size(const std::vector<uint8_t>& b) {
    size_t i = 2;
    int64_t v[2] = {0, 0};
    for (int k = 0; k < 2; ++k) {
        while (i < b.size() && (std::isspace(b[i]) || b[i] == '#')) {
            if (b[i] == '#')
                while (i < b.size() && b[i] != '\n') ++i;
            else
                ++i;
        }
        const size_t start = i;
        while (i < b.size() && std::isdigit(b[i]) && i - start < 10) v[k] = v[k] * 10 + (b[i++] - '0');
        if (i == start) return std::nullopt;
    }
    return size_of(v[0], v[1]);
}

}  // namespace

std::optional<cv::Size> image_header_size(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::vector<uint8_t> b(64);
    if (!in.read(reinterpret_cast<char*>(b.data()), static_cast<std::streamsize>(b.size())) && in.gcount() < 16)
        return std::nullopt;
    b.resize(static_cast<size_t>(in.gcount()));
    in.clear();
    const auto starts = [&](const char* sig, size_t at = 0) {
        const size_t n = std::strlen(sig);
        return b.size() >= at + n && std::memcmp(b.data() + at, sig, n) == 0;
    };
    if (starts("\x89PNG\r\n\x1a\n") && b.size() >= 24 && starts("IHDR", 12)) return size_of(be32(b.data() + 16), be32(b.data() + 20));
    if (b[0] == 0xFF && b[1] == 0xD8) return jpeg_size(in);
    if (starts("BM") && b.size() >= 26) {
        const auto h = static_cast<int32_t>(le32(b.data() + 22));  // negative: rows stored top-down
        return size_of(static_cast<int32_t>(le32(b.data() + 18)), h < 0 ? -static_cast<int64_t>(h) : h);
    }
    if (b[0] == 'P' && b[1] >= '1' && b[1] <= '6') return pnm_size(b);
    if (starts("RIFF") && starts("WEBP", 8) && b.size() >= 30) {
        if (starts("VP8X", 12)) return size_of(int64_t{le24(b.data() + 24)} + 1, int64_t{le24(b.data() + 27)} + 1);
        if (starts("VP8L", 12)) {
            const uint32_t bits = le32(b.data() + 21);
            return size_of((bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1);
        }
        if (starts("VP8 ", 12)) return size_of(le32(b.data() + 26) & 0x3FFF, (le32(b.data() + 26) >> 16) & 0x3FFF);
    }
    return std::nullopt;
}

}  // namespace ranged
