// Capture thread. A corrupt frame is counted and skipped here; the frame loop never sees it.
#include "capture/capture_thread.hpp"

#include <chrono>

#include "common/log.hpp"

namespace ranged {

CaptureThread::CaptureThread(FrameSource& source, Mailbox<Frame>& mailbox, bool paced, long max_frames)
    : source_(source), mailbox_(mailbox), paced_(paced), max_frames_(max_frames), thread_([this] { run(); }) {}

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
    while (!stop_) {
        if (max_frames_ > 0 && static_cast<long>(stats_.frames) >= max_frames_) break;
        Frame f;
        const ReadStatus st = source_.read(f);
        if (st == ReadStatus::EndOfStream) break;
        if (st == ReadStatus::Corrupt) {
            ++stats_.corrupt;
            ++corrupt_run;
            log::rate_limited(log::Level::Warn, "corrupt", "frame " + std::to_string(f.index) + " of " +
                                                              source_.describe() + " could not be decoded; skipped");
            continue;
        }
        if (st == ReadStatus::Lost) {
            ++stats_.lost;
            break;
        }
        if (paced_) {
            if (first_time_s < 0) first_time_s = f.time_s;
            std::this_thread::sleep_until(start + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                                      std::chrono::duration<double>(f.time_s - first_time_s)));
        }
        f.corrupt_before = corrupt_run;
        corrupt_run = 0;
        f.arrival_ns = monotonic_ns();
        ++stats_.frames;
        if (!mailbox_.put(std::move(f))) break;
    }
    stats_.ended = true;
    mailbox_.close();
}

}  // namespace ranged
