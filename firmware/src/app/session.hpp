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
#include "io/sink.hpp"

namespace ranged {

// What survives a reload (SIGHUP) without a [state] folder: the counts.
struct Carry {
    std::vector<LineReport> counts;
};

class Session {
public:
    Session(const Config& config, const Options& options, const Carry& carry);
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
    // Stops the capture, saves the counts, flushes and releases every sink (outputs de-energized).
    void finish(Carry& carry);
    // The outputs a user configured (the banner and the summary name them); internal sinks are not listed.
    const std::vector<Sink*>& outputs() const { return outputs_; }

private:
    void open_source(const Config& config, const Options& options);
    // Merges the saved zone settings into `zones`; returns those applied.
    std::vector<ZoneSetting> restore_settings(const Config& config, std::vector<ZoneSetting>& zones);
    void restore_counts(const Config& config, const Carry& carry);
    void build_sinks(const Config& config, const Options& options);
    void banner(const Config& config) const;

    std::unique_ptr<FrameSource> source_;
    std::unique_ptr<ControlState> control_;
    StateStore store_;
    std::unique_ptr<FrameProcessor> processor_;
    std::vector<std::unique_ptr<Sink>> sinks_;  // outputs first (GPIO first of all), then internal sinks
    std::vector<Sink*> outputs_;
    std::unique_ptr<Mailbox<Frame>> mailbox_;
    std::unique_ptr<CaptureThread> capture_;
    bool lossless_ = false, paced_ = false;
    long max_frames_ = 0;
    bool finished_ = false;
    bool settings_refused_ = false;  // settings.json was refused at start
};

}  // namespace ranged
