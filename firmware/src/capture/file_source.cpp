// file: sources. Timestamps come from the frame number and rate, so --fast gives the same records.
#include "capture/file_source.hpp"

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <system_error>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "capture/image_header.hpp"
#include "common/log.hpp"

namespace ranged {

namespace fs = std::filesystem;

cv::Mat FileSource::read_image(const std::string& file) {
    // Refused from the header where the format allows, before anything is allocated: a 16000x16000 PNG
    // took 9 GB to decode. Other formats are checked once decoded.
    const auto header = image_header_size(file);
    const auto too_large = [&](const cv::Size& s) {
        return static_cast<int64_t>(s.width) * s.height > static_cast<int64_t>(max_image_px_);
    };
    if (header && too_large(*header)) {
        log::rate_limited(log::Level::Warn, "image-size",
                          file + ": " + std::to_string(header->width) + "x" + std::to_string(header->height) +
                              " is larger than max_image_px = " + std::to_string(max_image_px_) + "; not decoded");
        return {};
    }
    cv::Mat image;
    try {
        image = cv::imread(file, cv::IMREAD_COLOR);
    } catch (const cv::Exception&) {
        return {};  // counted and logged as a corrupt frame by the capture thread
    }
    if (!image.empty() && too_large(image.size())) {
        log::rate_limited(log::Level::Warn, "image-size",
                          file + ": " + std::to_string(image.cols) + "x" + std::to_string(image.rows) +
                              " is larger than max_image_px = " + std::to_string(max_image_px_));
        return {};
    }
    return image;
}

bool FileSource::open(std::string& error) {
    const bool glob = path_.find_first_of("*?[") != std::string::npos;
    if (glob) {
        std::vector<cv::String> found;
        try {
            cv::glob(path_, found, false);
        } catch (const cv::Exception&) {
            found.clear();
        }
        images_.assign(found.begin(), found.end());
        std::sort(images_.begin(), images_.end());
        if (images_.empty()) {
            error = "file:" + path_ + ": no image matches the pattern";
            return false;
        }
        fps_ = default_fps_;
        return true;
    }
    std::error_code ec;
    // A FIFO is a stream that may stall like a camera (tests feed one); a device node plays too.
    if (!fs::is_regular_file(path_, ec) && !fs::is_fifo(path_, ec) && !fs::is_character_file(path_, ec)) {
        error = "file:" + path_ + ": no such file";
        return false;
    }
    stream_ = !fs::is_regular_file(path_, ec);
    // FFmpeg probes up to 5 MB of a stream before its first frame; a live stream must start at once and not
    // buffer (a frame that waits in a buffer is a stale frame). OpenCV reads these options at open.
    const char* had = std::getenv("OPENCV_FFMPEG_CAPTURE_OPTIONS");  // a user's own options win
    if (stream_ && !had)
        ::setenv("OPENCV_FFMPEG_CAPTURE_OPTIONS", "probesize;32768|analyzeduration;0|fflags;nobuffer", 1);
    const bool opened = video_.open(path_, cv::CAP_FFMPEG) || video_.open(path_, cv::CAP_ANY);
    if (stream_ && !had) ::unsetenv("OPENCV_FFMPEG_CAPTURE_OPTIONS");
    if (!opened) {
        // A single still image is a one-frame sequence.
        if (!read_image(path_).empty()) {
            images_.push_back(path_);
            fps_ = default_fps_;
            return true;
        }
        error = "file:" + path_ + ": cannot be decoded as a video or an image";
        return false;
    }
    fps_ = video_.get(cv::CAP_PROP_FPS);
    if (!(fps_ > 0 && fps_ < 1000)) fps_ = default_fps_;
    return true;
}

ReadStatus FileSource::read(Frame& frame) {
    frame.index = next_index_;
    frame.time_s = static_cast<double>(next_index_) / fps_;
    if (!images_.empty()) {
        const auto n = static_cast<int64_t>(images_.size());
        if (next_index_ >= n && !loop_) return ReadStatus::EndOfStream;
        frame.image = read_image(images_[static_cast<size_t>(next_index_ % n)]);
        ++next_index_;
        return frame.image.empty() ? ReadStatus::Corrupt : ReadStatus::Ok;
    }
    // grab() fails at the end; a grab that works but retrieve() that fails is a damaged frame.
    // Looping seeks back to the first frame (FFV1 and MJPEG frames are all key frames); the index goes on.
    if (!video_.grab() && !(loop_ && !stream_ && next_index_ > 0 && video_.set(cv::CAP_PROP_POS_FRAMES, 0) && video_.grab()))
        return ReadStatus::EndOfStream;
    ++next_index_;
    if (!video_.retrieve(frame.image) || frame.image.empty()) return ReadStatus::Corrupt;
    if (frame.image.channels() == 1) cv::cvtColor(frame.image, frame.image, cv::COLOR_GRAY2BGR);
    return ReadStatus::Ok;
}

std::string FileSource::describe() const {
    return "file:" + path_ + (images_.empty() ? " (video, " : " (" + std::to_string(images_.size()) + " images, ") +
           cv::format("%.2f", fps_) + " fps)";
}

}  // namespace ranged
