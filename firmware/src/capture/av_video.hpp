// A video file or stream read with Debian's FFmpeg libraries (libavformat, libavcodec, libswscale), so that
// a damaged frame is known as one. OpenCV's VideoCapture reports none: a bad MJPEG frame made grab() fail
// (read as the end of the file) and an FFV1 slice whose CRC failed came back as a good frame.
#pragma once

#include <cstdint>
#include <string>

#include <opencv2/core.hpp>

struct AVFormatContext;
struct AVCodecContext;
struct AVPacket;
struct AVFrame;
struct SwsContext;

namespace ranged {

class AvVideo {
public:
    enum class Result {
        Frame,    // `bgr` holds the next frame
        Damaged,  // the next frame could not be decoded, or the decoder found an error in it; skip it
        End,      // the end of the file (or the writer of a stream closed it)
        Failed,   // reading stopped with an error (an I/O error, or the container cannot be read on)
    };

    AvVideo() = default;
    ~AvVideo();
    AvVideo(const AvVideo&) = delete;
    AvVideo& operator=(const AvVideo&) = delete;

    // `live`: a FIFO or device that must start at once (no 5 MB probe, no buffering). False and `error`
    // when the file is not a video FFmpeg can decode. Frames of more than `max_px` pixels are damaged.
    bool open(const std::string& path, bool live, long max_px, std::string& error);
    void close();
    // Frames are numbered as they are decoded, as OpenCV did: container timestamps are not trusted to number
    // them (real MPEG files skip a frame period at the start). A block the demuxer drops without a word is
    // therefore not seen as a frame, but the end of the file is checked against the length it declares.
    Result next(cv::Mat& bgr);
    // Back to the first frame (for --loop); false when the container cannot seek.
    bool rewind();
    double fps() const { return fps_; }
    // Why next() returned Failed.
    const std::string& failure() const { return failure_; }
    // Slice threads for every decoder opened after the call; 0 (the default) lets FFmpeg pick one per core.
    // The bench decodes with one: how a frame's slices are shared between the calling thread and FFmpeg's
    // workers varies from run to run, and that would show in the calling thread's instruction count.
    static void set_decoder_threads(int threads);

private:
    bool convert(cv::Mat& bgr);
    Result end();

    AVFormatContext* format_ = nullptr;
    AVCodecContext* codec_ = nullptr;
    AVPacket* packet_ = nullptr;
    AVFrame* frame_ = nullptr;
    SwsContext* sws_ = nullptr;
    int stream_ = -1;
    long max_px_ = 0;
    double fps_ = 0;
    int64_t declared_frames_ = 0;  // the length the container declares (0: unknown, as for a stream)
    int64_t declared_slack_ = 0;   // frames the declared length may be off by (a rounded duration)
    int64_t next_frame_ = 0;       // frames decoded or found damaged so far
    int64_t refused_pending_ = 0;  // packets a reordering decoder refused whose frames have not come out
    bool draining_ = false;     // the file ended; the decoder is giving up the frames it still holds
    uint64_t seen_errors_ = 0;  // decoder errors logged so far (see the log hook in av_video.cpp)
    int bad_reads_in_row_ = 0;
    std::string failure_;
};

}  // namespace ranged
