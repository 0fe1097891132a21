// Image sizes from headers, by content: each format OpenCV writes here, under a name that says nothing.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <unistd.h>

#include "capture/image_header.hpp"

namespace ranged {
namespace {

TEST(ImageHeader, ReadsTheSizeOfEachFormatFromItsContent) {
    const auto dir = std::filesystem::temp_directory_path() / ("ranged-header-" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir);
    const cv::Mat image(37, 53, CV_8UC3, cv::Scalar(10, 200, 30));
    for (const char* ext : {".png", ".jpg", ".bmp", ".ppm", ".pgm", ".webp"}) {
        std::vector<uint8_t> bytes;
        cv::Mat src = image;
        if (std::string(ext) == ".pgm") cv::cvtColor(image, src, cv::COLOR_BGR2GRAY);
        ASSERT_TRUE(cv::imencode(ext, src, bytes)) << ext;
        const auto path = dir / "frame.bin";  // the name tells nothing
        std::ofstream(path, std::ios::binary).write(reinterpret_cast<const char*>(bytes.data()),
                                                    static_cast<std::streamsize>(bytes.size()));
        const auto size = image_header_size(path.string());
        ASSERT_TRUE(size) << ext;
        EXPECT_EQ(*size, cv::Size(53, 37)) << ext;
    }
    std::ofstream(dir / "junk.bin", std::ios::binary) << "not an image at all, just text";
    EXPECT_FALSE(image_header_size((dir / "junk.bin").string()));
    EXPECT_FALSE(image_header_size((dir / "missing.bin").string()));
    std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace ranged
