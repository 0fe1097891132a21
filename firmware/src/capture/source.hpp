// The interface every frame source implements (files, side-by-side splitter, V4L2, libcamera).
#pragma once

#include <memory>
#include <optional>
#include <string>

#include "capture/frame.hpp"
#include "config/config.hpp"

namespace ranged {

enum class ReadStatus {
    Ok,
    EndOfStream,  // a file ended: the daemon reports a summary and exits 0
    Corrupt,      // this frame could not be decoded; the next may be fine
    Lost,         // the device is gone; the capture thread re-opens with backoff
    Timeout,      // a live camera had no frame within its poll interval; ask again
    Failed,       // a file or stream cannot be read on (an I/O error): the daemon exits 1, systemd restarts it
};

// Exposure and gain set while running (the web page): unset keeps what the camera does now.
struct CameraControls {
    std::optional<int> exposure_us;  // manual exposure time, microseconds
    std::optional<double> gain;      // V4L2: the driver's units (whole numbers); libcamera: analogue gain, 1.0 = unity
};

class FrameSource {
public:
    virtual ~FrameSource() = default;
    // Opens the source; on failure returns false and says why in `error`. A live source may be opened
    // again after close() (the capture thread does so when a camera returns).
    virtual bool open(std::string& error) = 0;
    virtual void close() {}
    // Reads the next frame into `frame` (image, index, time_s).
    virtual ReadStatus read(Frame& frame) = 0;
    // A live camera drops stale frames; a recording never does and plays at its recorded rate.
    virtual bool live() const = 0;
    // Nominal frame rate, frames per second.
    virtual double fps() const = 0;
    virtual std::string describe() const = 0;
    // Frames a live camera had ready that were skipped for a newer one (the newest-frame policy).
    virtual uint64_t driver_drops() const { return 0; }
    // The last open() failed because the camera is not there (no such device node, yet): start-up waits for it
    // as for a camera lost while running (fault camera_lost, re-opened with backoff) instead of refusing.
    virtual bool absent() const { return false; }
    // Why the last read() returned Failed.
    virtual std::string failure() const { return {}; }
    // Sets exposure and gain now, between reads (the capture thread calls it); a camera that is opened again
    // keeps them. The reason when it cannot (no such control, out of the camera's range, not a camera).
    virtual std::optional<std::string> set_controls(const CameraControls& controls) { return check_controls(controls); }
    // Whether set_controls would take them, changing nothing: a pair checks both cameras before it sets either.
    virtual std::optional<std::string> check_controls(const CameraControls& /*controls*/) {
        return describe() + " has no exposure or gain control: a recording plays as it was recorded";
    }
};

struct SourceOptions {
    double default_fps = 30.0;  // for image sequences, which carry no rate
    long max_image_px = 16777216;  // image files larger than this are corrupt frames
    bool loop = false;             // a file starts again at its end
};

// The command line's overrides of the config's camera URIs (empty: the config's).
struct SourceOverrides {
    std::string source, left, right;
    bool loop = false;
};

// The camera the config names: [camera] source, or for [stereo] one side-by-side source or a left and right
// pair; nullptr and `error` (unknown scheme, a stereo source that is neither) when it cannot be built.
std::unique_ptr<FrameSource> make_configured_source(const Config& config, const SourceOverrides& overrides,
                                                    std::string& error);

// Builds a source from a URI (file:, sbs:, v4l2:, libcamera:); nullptr and `error` for an unknown scheme.
std::unique_ptr<FrameSource> make_source(const std::string& uri, const SourceOptions& options, std::string& error);

}  // namespace ranged
