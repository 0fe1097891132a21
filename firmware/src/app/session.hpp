// A session sets up one run (after the shape of libcamera's cam): opens the source, builds the ranging and
// the frame processor, restores state from the [state] folder, builds the sinks, logs the start-up banner.
// Every builder that refuses throws StartupError; run_daemon catches it once. A reload (SIGHUP) is a new
// session.
#pragma once

#include <memory>
#include <optional>
#include <vector>

#include "app/frame_processor.hpp"
#include "app/options.hpp"
#include "app/state_store.hpp"
#include "capture/capture_thread.hpp"
#include "capture/mailbox.hpp"
#include "capture/source.hpp"
#include "common/control.hpp"
#include "config/config.hpp"
#include "common/clock.hpp"
#include "io/gpio_lines.hpp"
#include "io/sink.hpp"

namespace ranged {

class GpioSink;

// What survives a reload (SIGHUP): the counts (without a [state] folder), and the GPIO lines when the new
// config drives the same ones, so that an output energized before the reload stays so until the new
// session's first frame decides, or stale_ms after the old session's last frame passes without one.
struct Carry {
    std::vector<LineReport> counts;
    std::unique_ptr<GpioLines> gpio_lines;
    std::string gpio_key;  // GpioSink::key of the config that requested them
    std::optional<Clock::time_point> last_frame_at;
    bool reloaded = false;  // a SIGHUP reload, not a start: the record file is continued, not rotated away
};

class Session {
public:
    Session(const Config& config, const Options& options, Carry& carry);
    ~Session();
    Session(const Session&) = delete;
    Session& operator=(const Session&) = delete;

    // Starts the capture thread: frames flow into the mailbox from here on.
    void start();
    FrameProcessor& processor() { return *processor_; }
    Mailbox<Frame>& mailbox() { return *mailbox_; }
    const CaptureStats& capture_stats() const { return capture_->stats(); }
    const FrameSource& source() const { return *source_; }

    // The loop's view for the processor: failed outputs and dropped frames.
    FrameContext context() const;
    void publish(const Report& report);
    void publish_idle(const Report& report);
    // Stops the capture, saves the counts, flushes and releases every sink (outputs de-energized). For a
    // reload, the GPIO lines are handed to `carry` as they are instead.
    void finish(Carry& carry, bool reloading = false);
    // The outputs a user configured (the banner and the summary name them); internal sinks are not listed.
    const std::vector<Sink*>& outputs() const { return outputs_; }

private:
    void open_source(const Config& config, const Options& options);
    // Merges the saved zone settings into `zones`; returns those applied.
    // The overrides in settings.json the config still agrees with; `zones` and `lines` (the config's) get them.
    Overrides restore_settings(const Config& config, std::vector<ZoneSetting>& zones, std::vector<LineSetting>& lines);
    void restore_counts(const Config& config, const Carry& carry);
    void build_sinks(const Config& config, const Options& options, Carry& carry);
    void banner(const Config& config) const;

    std::unique_ptr<FrameSource> source_;
    std::unique_ptr<ControlState> control_;
    StateStore store_;
    std::unique_ptr<FrameProcessor> processor_;
    std::vector<std::unique_ptr<Sink>> sinks_;  // outputs first (GPIO first of all), then internal sinks
    std::vector<Sink*> outputs_;
    GpioSink* gpio_ = nullptr;  // in sinks_, when configured
    std::unique_ptr<Mailbox<Frame>> mailbox_;
    std::unique_ptr<CaptureThread> capture_;
    bool lossless_ = false, paced_ = false;
    long max_frames_ = 0;
    std::string start_error_;  // the camera was not there at start: why (open_source)
    bool finished_ = false;
    bool settings_refused_ = false;  // settings.json was refused at start
    std::string settings_refused_why_;
};

}  // namespace ranged
