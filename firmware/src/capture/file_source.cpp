// file: sources. Timestamps come from the frame number and rate, so --fast gives the same records.
#include "capture/file_source.hpp"

#include <algorithm>
#include <filesystem>
#include <system_error>

#include <opencv2/imgcodecs.hpp>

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
    // A still image (known by its content, or else decoded) is a one-frame sequence; FFmpeg would open one it
    // knows by content as a video and decode it without the size check.
    const bool still = !stream_ && image_header_size(path_);
    std::string why;
    if (still || !video_.open(path_, stream_, max_image_px_, why)) {
        if (still || (!stream_ && !read_image(path_).empty())) {
            images_.push_back(path_);
            fps_ = default_fps_;
            return true;
        }
        error = "file:" + path_ + ": cannot be decoded as a video or an image (" + why + ")";
        return false;
    }
    fps_ = video_.fps();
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
    AvVideo::Result r = video_.next(frame.image);
    // Looping seeks back to the first frame; the index goes on.
    if (r == AvVideo::Result::End && loop_ && !stream_ && next_index_ > 0 && video_.rewind()) r = video_.next(frame.image);
    switch (r) {
        case AvVideo::Result::Frame: ++next_index_; return ReadStatus::Ok;
        // A damaged frame keeps its place in time: the frames after it keep their timestamps.
        case AvVideo::Result::Damaged: ++next_index_; return ReadStatus::Corrupt;
        case AvVideo::Result::End: return ReadStatus::EndOfStream;
        case AvVideo::Result::Failed: break;
    }
    failure_ = "file:" + path_ + ": " + video_.failure();
    return ReadStatus::Failed;
}

std::string FileSource::describe() const {
    return "file:" + path_ + (images_.empty() ? " (video, " : " (" + std::to_string(images_.size()) + " images, ") +
           cv::format("%.2f", fps_) + " fps)";
}

}  // namespace ranged
