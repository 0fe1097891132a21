// The frame loop: take a frame, process it into a Report, hand the report to the sinks; reload on SIGHUP.
// Setting up is the Session's (app/session), the per-frame policy the FrameProcessor's (app/frame_processor).
#include "app/pipeline.hpp"

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <fstream>
#include <future>
#include <optional>

#include <opencv2/core/utility.hpp>

#include "app/notify.hpp"
#include "app/run_summary.hpp"
#include "common/clock.hpp"
#include "common/log.hpp"
#include "common/startup_error.hpp"
#include "common/text.hpp"

namespace ranged {

namespace {

std::atomic<bool> g_stop{false};
std::atomic<bool> g_reload{false};

// SIGHUP: the new config must pass every check before the old one is given up. Runs on a thread of its own
// while the frame loop goes on: reading (a regular file of bounded size, never a FIFO) and checking the
// calibration files it names take what they take, and the outputs keep following the frames meanwhile.
std::optional<Config> check_new_config(const std::string& file, const Options& opt) {
    LoadResult next = check_config_file(file, opt);
    if (!next.ok()) {
        log::error("SIGHUP: the new config is refused; the running one stays in force:");
        for (const auto& p : next.problems) log::error("  " + p.format());
        return std::nullopt;
    }
    for (const auto& p : next.problems) log::warn("SIGHUP: " + p.format());
    log::info("SIGHUP: " + file + " is valid; restarting with it");
    return next.config;
}

}  // namespace

void request_stop() { g_stop = true; }
void request_reload() { g_reload = true; }

int run_daemon(const Config& config, const Options& opt, Carry& carry, Config& reloaded) {
    // The frame loop's OpenCV work stays on its thread, so a frame's time does not depend on what else the
    // board runs; only the stereo matcher spreads over [stereo] threads, in bands of its own.
    cv::setNumThreads(1);
    std::unique_ptr<Session> session;
    try {
        session = std::make_unique<Session>(config, opt, carry);
    } catch (const StartupError& e) {
        log::error(e.what());
        return 2;
    }
    Session& s = *session;
    s.start();
    // Outputs are requested de-energized and the servers listen: now systemd may consider us started.
    notify::ready();

    RunSummary summary;
    const auto t_start = Clock::now();
    // After a reload, staleness counts from the old session's last frame: outputs kept across the reload are
    // held no longer than stale_ms without a frame, as at any other time.
    auto last_frame_at = carry.last_frame_at.value_or(t_start);
    carry.last_frame_at.reset();
    // Wake at least every 100 ms, so a lost camera shows at once and not only after stale_ms.
    const auto poll_ms = std::chrono::milliseconds(std::min(config.faults.stale_ms, 100));
    int exit_code = 0;
    std::future<std::optional<Config>> pending;  // a new config being checked (SIGHUP)
    while (!g_stop) {
        notify::loop_alive();
        // One check at a time; a SIGHUP during one is answered after it.
        if (!pending.valid() && g_reload.exchange(false))
            pending = std::async(std::launch::async, check_new_config, config.file, std::cref(opt));
        if (pending.valid() && pending.wait_for(std::chrono::seconds(0)) == std::future_status::ready) {
            if (auto next = pending.get()) {
                reloaded = std::move(*next);
                exit_code = kExitReload;
                break;
            }
        }
        Frame frame;
        const TakeStatus st = s.mailbox().take(frame, poll_ms);
        if (st == TakeStatus::Closed) break;
        if (st == TakeStatus::Timeout) {
            const bool stale = Clock::now() - last_frame_at >= std::chrono::milliseconds(config.faults.stale_ms);
            const bool lost = s.capture_stats().camera_lost;
            if (stale || lost) {
                FrameContext context = s.context();
                context.since_frame_ms = ms_between(last_frame_at, Clock::now());
                s.publish_idle(s.processor().idle(stale, lost, context));
            }
            continue;
        }
        const auto t0 = Clock::now();
        last_frame_at = t0;
        const Report r = s.processor().process(frame, s.context());
        s.publish(r);
        const double total_ms = ms_between(t0, Clock::now());
        s.processor().account(total_ms);
        summary.add(r, total_ms);
    }
    // A source that failed is not a recording that ended: a non-zero exit makes systemd start us again.
    const bool source_failed = s.capture_stats().failed && !g_stop && exit_code == 0;
    if (source_failed) exit_code = kExitSourceFailed;
    if (exit_code == kExitReload) notify::reloading();
    else notify::stopping();
    if (g_stop) log::info("stop requested: outputs de-energized");
    if (exit_code == kExitReload) {
        carry.last_frame_at = last_frame_at;
        carry.reloaded = true;
    }
    s.finish(carry, exit_code == kExitReload);

    RunSummary::Outcome o;
    o.wall_s = std::chrono::duration<double>(Clock::now() - t_start).count();
    o.corrupt = s.capture_stats().corrupt;
    o.dropped = s.mailbox().dropped();
    o.driver_drops = s.source().driver_drops();
    o.frames_with_objects = s.processor().frames_with_objects();
    if (source_failed) o.source_failure = s.source().failure();
    for (const auto* sink : s.outputs()) o.outputs.emplace_back(sink->name(), sink->stats());
    log::info(summary.line(o));
    if (opt.summary_json) {
        std::ofstream out(*opt.summary_json, std::ios::trunc);
        out << summary.json(o);
        if (!out) log::error(*opt.summary_json + ": cannot write the summary");
    }
    return exit_code;
}

}  // namespace ranged
