// Capture thread. A corrupt frame is counted and skipped here; the frame loop never sees it.
#include "capture/capture_thread.hpp"

#include <chrono>
#include <cstdio>

#include "common/log.hpp"
#include "common/text.hpp"

namespace ranged {

CaptureThread::CaptureThread(FrameSource& source, Mailbox<Frame>& mailbox, bool paced, long max_frames,
                             std::string start_error, ControlState* control)
    : source_(source),
      mailbox_(mailbox),
      paced_(paced),
      max_frames_(max_frames),
      start_lost_(!start_error.empty()),
      control_(control),
      last_error_(std::move(start_error)),
      thread_([this] { run(); }) {}

CaptureThread::~CaptureThread() { stop(); }

void CaptureThread::stop() {
    stop_ = true;
    mailbox_.close();
    if (thread_.joinable()) thread_.join();
}

void CaptureThread::run() {
    const auto start = std::chrono::steady_clock::now();
    double first_time_s = -1;
    uint32_t corrupt_run = 0;
    if (start_lost_) reopen();
    while (!stop_) {
        if (max_frames_ > 0 && static_cast<long>(stats_.frames) >= max_frames_) break;
        serve_controls();
        Frame f;
        const ReadStatus st = source_.read(f);
        if (st == ReadStatus::EndOfStream) break;
        if (st == ReadStatus::Failed) {
            // Not the end of a recording: the daemon exits non-zero and systemd starts it again.
            log::error(source_.failure() + " (source failed)");
            stats_.failed = true;
            break;
        }
        if (st == ReadStatus::Corrupt) {
            ++stats_.corrupt;
            ++corrupt_run;
            log::rate_limited(log::Level::Warn, "corrupt", "frame " + std::to_string(f.index) + " of " +
                                                              source_.describe() + " could not be decoded; skipped");
            continue;
        }
        if (st == ReadStatus::Timeout) continue;
        if (st == ReadStatus::Lost) {
            ++stats_.lost;
            if (!source_.live()) break;
            reopen();
            continue;
        }
        if (paced_) {
            if (first_time_s < 0) first_time_s = f.time_s;
            std::this_thread::sleep_until(start + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                                      std::chrono::duration<double>(f.time_s - first_time_s)));
        }
        f.corrupt_before = corrupt_run;
        corrupt_run = 0;
        f.arrival_ns = monotonic_ns();
        stats_.camera_lost = false;
        ++stats_.frames;
        if (!mailbox_.put(std::move(f))) break;
    }
    stats_.ended = true;
    mailbox_.close();
}

// A live camera that is gone (unplugged, driver reset) is re-opened with backoff: 0.25 s doubling to
// 4 s, so a camera that returns is back within 4 s and a missing one costs little CPU. The frame loop
// meanwhile raises camera_lost and stale_frames and keeps every output in its safe state.
void CaptureThread::serve_controls() {
    // Between reads, on this thread: the source's device is never touched by two threads at once, and a
    // camera being re-opened is not changed under the re-open.
    if (!control_) return;
    CameraSetting asked;
    uint64_t ticket = 0;
    if (!control_->take_camera_request(asked, ticket)) return;
    const auto why = source_.set_controls({asked.exposure_us, asked.gain});
    if (why) log::warn("camera controls from " + asked.origin + " refused: " + *why);
    else
        log::info(source_.describe() + ": " + (asked.exposure_us ? "exposure_us " + std::to_string(*asked.exposure_us) : "") +
                  (asked.exposure_us && asked.gain ? ", " : "") +
                  (asked.gain ? "gain " + shortest(*asked.gain) : "") + " (set by " + asked.origin + ")");
    control_->answer_camera(ticket, why, asked);
}

void CaptureThread::reopen() {
    stats_.camera_lost = true;
    if (!start_lost_) log::error(source_.describe() + ": camera lost (fault camera_lost); re-opening with backoff");
    start_lost_ = false;  // the session said so at start
    source_.close();
    auto backoff = std::chrono::milliseconds(250);
    std::string error, last_error;
    while (!stop_) {
        const auto until = std::chrono::steady_clock::now() + backoff;
        while (!stop_ && std::chrono::steady_clock::now() < until) {
            serve_controls();  // answered (refused: not open) at once, not after the backoff
            std::this_thread::sleep_for(std::chrono::milliseconds(50));
        }
        if (stop_) return;
        if (source_.open(error)) {
            {
                std::lock_guard<std::mutex> lock(error_mutex_);
                last_error_.clear();
            }
            // camera_lost stays until the first good frame is delivered: an open camera is not yet
            // a working one.
            log::info(source_.describe() + ": camera back; re-opened");
            // Exposure and gain set at run time (or restored at start for a camera not there then) hold for
            // the camera that comes back too.
            if (control_) {
                const CameraSetting c = control_->camera();
                if (!c.empty())
                    if (auto why = source_.set_controls({c.exposure_us, c.gain}))
                        log::warn("camera: exposure and gain from " + c.origin + " not set again: " + *why);
            }
            return;
        }
        if (error != last_error) log::warn("re-open failed: " + error);
        {
            std::lock_guard<std::mutex> lock(error_mutex_);
            last_error_ = error;
        }
        last_error = error;
        backoff = std::min(backoff * 2, std::chrono::milliseconds(4000));
    }
}

}  // namespace ranged
