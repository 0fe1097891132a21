// Reading video through libavformat/libavcodec. Why not OpenCV's VideoCapture: it hides decode errors (see
// the header). How a damaged frame is known:
//  - the decoder refuses the packet (avcodec_send_packet < 0), or
//  - the frame comes back flagged (AV_FRAME_FLAG_CORRUPT, decode_error_flags: H.264 and others), or
//  - the decoder logged an error while decoding it. FFmpeg 5.1's FFV1 decoder finds a slice CRC mismatch,
//    logs it, conceals the slice from the previous frame and flags nothing; the log is the only sign. So a
//    process-wide av_log callback counts errors per codec context. Frame threading is off (slice threads
//    only), so every message of a decoder names the one context we opened, and the frames of
//    FFV1/MJPEG/raw video come out of the packet that made them: an error is charged to the frame that
//    follows it.
#include "capture/av_video.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdarg>
#include <mutex>
#include <unordered_map>

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/error.h>
#include <libavutil/log.h>
#include <libswscale/swscale.h>
}

#include "common/log.hpp"

namespace ranged {

namespace {

// Errors logged per open decoder context; FFmpeg's own messages go to our log (rate-limited, as every
// frame-path message is) instead of straight to stderr.
std::mutex g_errors_mutex;
std::unordered_map<const void*, uint64_t> g_errors;
std::atomic<int> g_decoder_threads{0};

void log_hook(void* avcl, int level, const char* fmt, va_list args) {
    if (level > AV_LOG_ERROR) return;  // warnings and chatter: FFmpeg's probing says a lot
    {
        std::lock_guard<std::mutex> lock(g_errors_mutex);
        auto it = g_errors.find(avcl);
        if (it != g_errors.end()) ++it->second;
    }
    char line[512];
    int print_prefix = 1;
    av_log_format_line2(avcl, level, fmt, args, line, sizeof line, &print_prefix);
    std::string text(line);
    while (!text.empty() && (text.back() == '\n' || text.back() == '\r')) text.pop_back();
    if (!text.empty()) log::rate_limited(log::Level::Warn, "ffmpeg", "ffmpeg: " + text);
}

uint64_t errors_of(const void* context) {
    std::lock_guard<std::mutex> lock(g_errors_mutex);
    auto it = g_errors.find(context);
    return it == g_errors.end() ? 0 : it->second;
}

std::string av_error(int code) {
    char text[AV_ERROR_MAX_STRING_SIZE] = {};
    av_strerror(code, text, sizeof text);
    return text;
}

// Demuxer errors in a row that are not the end of the file before reading is given up as failed (a
// damaged block is skipped; a container that cannot be read on is an error).
constexpr int kMaxBadReadsInRow = 32;

}  // namespace

AvVideo::~AvVideo() { close(); }

void AvVideo::set_decoder_threads(int threads) { g_decoder_threads = std::max(0, threads); }

void AvVideo::close() {
    if (codec_) {
        std::lock_guard<std::mutex> lock(g_errors_mutex);
        g_errors.erase(codec_);
    }
    sws_freeContext(sws_);
    sws_ = nullptr;
    av_frame_free(&frame_);
    av_packet_free(&packet_);
    avcodec_free_context(&codec_);
    avformat_close_input(&format_);
    stream_ = -1;
    draining_ = false;
    seen_errors_ = 0;
    bad_reads_in_row_ = 0;
    declared_frames_ = 0;
    declared_slack_ = 0;
    next_frame_ = 0;
    refused_pending_ = 0;
    failure_.clear();
}

bool AvVideo::open(const std::string& path, bool live, long max_px, std::string& error) {
    close();
    max_px_ = max_px;
    static std::once_flag hook_once;
    std::call_once(hook_once, [] { av_log_set_callback(log_hook); });
    AVDictionary* format_options = nullptr;
    if (live) {
        // FFmpeg probes up to 5 MB of a stream before its first frame; a live stream must start at once and
        // not buffer (a frame that waits in a buffer is a stale frame).
        av_dict_set(&format_options, "probesize", "32768", 0);
        av_dict_set(&format_options, "analyzeduration", "0", 0);
        av_dict_set(&format_options, "fflags", "nobuffer", 0);
    }
    int rc = avformat_open_input(&format_, path.c_str(), nullptr, &format_options);
    av_dict_free(&format_options);
    if (rc < 0) {
        error = av_error(rc);
        return false;
    }
    if ((rc = avformat_find_stream_info(format_, nullptr)) < 0) {
        error = av_error(rc);
        close();
        return false;
    }
    const AVCodec* decoder = nullptr;
    stream_ = av_find_best_stream(format_, AVMEDIA_TYPE_VIDEO, -1, -1, &decoder, 0);
    if (stream_ < 0 || !decoder) {
        error = stream_ == AVERROR_DECODER_NOT_FOUND ? "no decoder for its video" : "no video stream";
        close();
        return false;
    }
    AVStream* stream = format_->streams[stream_];
    codec_ = avcodec_alloc_context3(decoder);
    if (!codec_ || avcodec_parameters_to_context(codec_, stream->codecpar) < 0) {
        error = "cannot set up the decoder";
        close();
        return false;
    }
    // Slice threads only: frame threads decode on copies of the context (their errors would name another
    // context) and delay each frame by a frame per thread.
    codec_->thread_count = g_decoder_threads.load();
    codec_->thread_type = FF_THREAD_SLICE;
    codec_->pkt_timebase = stream->time_base;
    {
        std::lock_guard<std::mutex> lock(g_errors_mutex);
        g_errors[codec_] = 0;
    }
    AVDictionary* codec_options = nullptr;
    // crccheck: FFV1 slice CRCs and other checksums. Not "bitstream", "buffer" or "explode": they make
    // decoders refuse frames whose pixels are whole (the real hallway.mpg's last frame, whose slice data has
    // trailing bits); damage that spoils pixels (an MJPEG frame's entropy data) is logged as an error anyway.
    av_dict_set(&codec_options, "err_detect", "crccheck", 0);
    rc = avcodec_open2(codec_, decoder, &codec_options);
    av_dict_free(&codec_options);
    if (rc < 0) {
        error = "cannot open the " + std::string(decoder->name) + " decoder: " + av_error(rc);
        close();
        return false;
    }
    packet_ = av_packet_alloc();
    frame_ = av_frame_alloc();
    const AVRational rate = stream->avg_frame_rate.num > 0 ? stream->avg_frame_rate : stream->r_frame_rate;
    fps_ = rate.num > 0 && rate.den > 0 ? av_q2d(rate) : 0.0;
    if (!live && fps_ > 0) {
        if (stream->nb_frames > 0) {  // a frame count (AVI's index, MP4's sample table): exact
            declared_frames_ = stream->nb_frames;
            declared_slack_ = 0;
        } else if (format_->duration > 0 && format_->duration_estimation_method != AVFMT_DURATION_FROM_BITRATE) {
            // a duration from the timestamps (Matroska): one frame either way; one guessed from the bit rate
            // (MPEG program streams) is no promise
            declared_frames_ = static_cast<int64_t>(
                std::llround(static_cast<double>(format_->duration) / AV_TIME_BASE * fps_));
            declared_slack_ = 1;
        }
    }
    return true;
}

bool AvVideo::convert(cv::Mat& bgr) {
    const auto format = static_cast<AVPixelFormat>(frame_->format);
    if (frame_->width <= 0 || frame_->height <= 0 || format == AV_PIX_FMT_NONE) return false;
    if (static_cast<int64_t>(frame_->width) * frame_->height > max_px_) {
        log::rate_limited(log::Level::Warn, "image-size",
                          std::to_string(frame_->width) + "x" + std::to_string(frame_->height) +
                              " video frame is larger than max_image_px = " + std::to_string(max_px_));
        return false;
    }
    // The flags OpenCV's reader uses, so a recording gives the same pixels through either.
    sws_ = sws_getCachedContext(sws_, frame_->width, frame_->height, format, frame_->width, frame_->height,
                                AV_PIX_FMT_BGR24, SWS_BICUBIC, nullptr, nullptr, nullptr);
    if (!sws_) return false;
    bgr.create(frame_->height, frame_->width, CV_8UC3);
    uint8_t* planes[4] = {bgr.data, nullptr, nullptr, nullptr};
    int strides[4] = {static_cast<int>(bgr.step[0]), 0, 0, 0};
    return sws_scale(sws_, frame_->data, frame_->linesize, 0, frame_->height, planes, strides) == frame_->height;
}

AvVideo::Result AvVideo::next(cv::Mat& bgr) {
    if (!codec_) return Result::End;
    for (;;) {
        int rc = avcodec_receive_frame(codec_, frame_);
        if (rc == 0) {
            ++next_frame_;
            const uint64_t errors = errors_of(codec_);
            const bool logged = errors != seen_errors_;
            seen_errors_ = errors;
            const bool flagged = (frame_->flags & AV_FRAME_FLAG_CORRUPT) != 0 || frame_->decode_error_flags != 0;
            if (flagged && refused_pending_ > 0) --refused_pending_;  // the refused frame, put out after all
            const bool ok = !logged && !flagged && convert(bgr);
            av_frame_unref(frame_);
            return ok ? Result::Frame : Result::Damaged;
        }
        if (rc == AVERROR_EOF || (rc == AVERROR(EAGAIN) && draining_)) {
            if (refused_pending_ > 0) {  // refused frames the decoder never put out
                --refused_pending_;
                ++next_frame_;
                return Result::Damaged;
            }
            return end();
        }
        if (rc != AVERROR(EAGAIN)) {  // the decoder gave up on a frame
            ++next_frame_;
            return Result::Damaged;
        }

        rc = av_read_frame(format_, packet_);
        if (rc == AVERROR_EOF || (rc < 0 && format_->pb && avio_feof(format_->pb) && !format_->pb->error)) {
            draining_ = true;
            avcodec_send_packet(codec_, nullptr);  // hand over the frames it still holds
            continue;
        }
        if (rc == AVERROR(EAGAIN)) continue;
        if (rc < 0) {
            // An I/O error ends the source; a block the demuxer cannot parse is skipped, a run of them ends it.
            if ((format_->pb && format_->pb->error) || ++bad_reads_in_row_ > kMaxBadReadsInRow) {
                failure_ = "reading stopped after frame " + std::to_string(next_frame_) + ": " + av_error(rc);
                return Result::Failed;
            }
            return Result::Damaged;
        }
        bad_reads_in_row_ = 0;
        if (packet_->stream_index != stream_) {
            av_packet_unref(packet_);
            continue;
        }
        rc = avcodec_send_packet(codec_, packet_);
        av_packet_unref(packet_);
        if (rc < 0 && rc != AVERROR(EAGAIN)) {
            seen_errors_ = errors_of(codec_);  // the refusal's own log line is this frame's, not the next one's
            // A decoder that reorders frames (MPEG-1/2, H.264 with B-frames) may still put out the refused
            // frame, concealed and flagged corrupt, a frame or more later: it is counted then, once. One that
            // does not reorder (MJPEG, FFV1, raw) never will: it is counted now, in its place.
            if (codec_->has_b_frames > 0) {
                ++refused_pending_;
                continue;
            }
            ++next_frame_;
            return Result::Damaged;
        }
    }
}

// The end of the file; a file that ends well before the length its container declares was cut short or
// damaged past repair (the demuxer found nothing more it could read): that is an error, not an end.
AvVideo::Result AvVideo::end() {
    if (declared_frames_ > 0 && next_frame_ + declared_slack_ < declared_frames_) {
        failure_ = "the file ends after " + std::to_string(next_frame_) + " of the " +
                   std::to_string(declared_frames_) + " frames its container declares (cut short or damaged; " +
                   std::to_string(declared_frames_ - next_frame_) + " never came)";
        return Result::Failed;
    }
    return Result::End;
}

bool AvVideo::rewind() {
    if (!format_ || !codec_) return false;
    if (av_seek_frame(format_, stream_, format_->streams[stream_]->start_time == AV_NOPTS_VALUE
                                            ? 0
                                            : format_->streams[stream_]->start_time,
                      AVSEEK_FLAG_BACKWARD) < 0)
        return false;
    avcodec_flush_buffers(codec_);
    draining_ = false;
    next_frame_ = 0;
    refused_pending_ = 0;
    return true;
}

}  // namespace ranged
