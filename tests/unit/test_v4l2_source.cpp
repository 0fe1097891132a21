// The V4L2 source's URI options and its refusals on nodes that are not cameras. Streaming from a real
// driver is tested against the kernel's virtual camera (vivid) in tests/vm.
#include <gtest/gtest.h>

#include "capture/source.hpp"
#include "capture/v4l2_source.hpp"

using namespace ranged;

TEST(V4l2Uri, OptionsAndDefaults) {
    V4l2Options o;
    std::string err;
    ASSERT_TRUE(parse_v4l2_uri("/dev/video2?width=1280&height=720&fps=60&format=MJPG&exposure_us=2000&gain=8&buffers=2", o, err))
        << err;
    EXPECT_EQ(o.device, "/dev/video2");
    EXPECT_EQ(o.width_px, 1280);
    EXPECT_EQ(o.height_px, 720);
    EXPECT_EQ(o.fps, 60);
    EXPECT_EQ(o.format, "MJPG");
    EXPECT_EQ(o.exposure_us.value_or(0), 2000);
    EXPECT_EQ(o.gain.value_or(0), 8);
    EXPECT_EQ(o.buffers, 2);
    V4l2Options d;
    ASSERT_TRUE(parse_v4l2_uri("1", d, err));
    EXPECT_EQ(d.device, "/dev/video1");
    EXPECT_EQ(d.width_px, 640);
    EXPECT_EQ(d.format, "auto");
    EXPECT_FALSE(d.exposure_us.has_value());
}

TEST(V4l2Uri, BadOptionsNameTheOptionAndWhatWasExpected) {
    V4l2Options o;
    std::string err;
    EXPECT_FALSE(parse_v4l2_uri("/dev/video0?widht=640", o, err));
    EXPECT_NE(err.find("unknown option \"widht\"; expected width, height, fps, format, exposure_us, gain or buffers"),
              std::string::npos)
        << err;
    EXPECT_FALSE(parse_v4l2_uri("/dev/video0?format=H264", o, err));
    EXPECT_NE(err.find("format=H264: expected auto, MJPG, YUYV, GREY or BGR3"), std::string::npos) << err;
    EXPECT_FALSE(parse_v4l2_uri("/dev/video0?buffers=1", o, err));
    EXPECT_NE(err.find("buffers=1"), std::string::npos) << err;
    EXPECT_FALSE(parse_v4l2_uri("/dev/video0?fps=thirty", o, err));
    EXPECT_FALSE(parse_v4l2_uri("", o, err));
    EXPECT_NE(err.find("no device"), std::string::npos) << err;
}

TEST(V4l2Source, RefusesNodesThatAreNotCameras) {
    std::string err;
    auto missing = make_source("v4l2:/dev/video-none-here", {}, err);
    ASSERT_TRUE(missing);
    EXPECT_FALSE(missing->open(err));
    EXPECT_NE(err.find("/dev/video-none-here: cannot open"), std::string::npos) << err;
    auto null = make_source("v4l2:/dev/null", {}, err);
    ASSERT_TRUE(null);
    EXPECT_FALSE(null->open(err));
    EXPECT_NE(err.find("/dev/null: not a V4L2 device"), std::string::npos) << err;
    EXPECT_EQ(null->read(*std::make_unique<Frame>()), ReadStatus::Lost);
}

#ifdef RANGED_HAVE_LIBCAMERA
#include "capture/libcamera_source.hpp"

TEST(LibcameraUri, OptionsAndBadOptions) {
    LibcameraOptions o;
    std::string err;
    ASSERT_TRUE(parse_libcamera_uri("1?width=960&height=720&timeout_ms=500", o, err)) << err;
    EXPECT_EQ(o.camera, "1");
    EXPECT_EQ(o.width_px, 960);
    EXPECT_EQ(o.timeout_ms, 500);
    EXPECT_FALSE(parse_libcamera_uri("0?timeout_ms=10", o, err));
    EXPECT_NE(err.find("libcamera:0?timeout_ms=10: option timeout_ms=10: expected a timeout in milliseconds, 50 to 60000"),
              std::string::npos)
        << err;
    EXPECT_FALSE(parse_libcamera_uri("0?fsp=30", o, err));
    EXPECT_NE(err.find("unknown option \"fsp\"; expected width, height, fps, buffers, timeout_ms, exposure_us or gain"), std::string::npos)
        << err;
    EXPECT_FALSE(parse_libcamera_uri("", o, err));
    EXPECT_NE(err.find("no camera"), std::string::npos) << err;
}
#endif
