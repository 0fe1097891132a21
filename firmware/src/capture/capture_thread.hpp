// One thread per source: reads frames, stamps their arrival, and hands them to the mailbox.
#pragma once

#include <atomic>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "capture/mailbox.hpp"
#include "capture/source.hpp"
#include "common/control.hpp"

namespace ranged {

struct CaptureStats {
    std::atomic<uint64_t> frames{0};
    std::atomic<uint64_t> corrupt{0};
    std::atomic<uint64_t> lost{0};
    std::atomic<bool> ended{false};
    std::atomic<bool> failed{false};  // the source ended with an error (ReadStatus::Failed): exit 1
    std::atomic<bool> camera_lost{false};  // a live camera is gone and is being re-opened
};

class CaptureThread {
public:
    // `paced`: a recording is released at its recorded rate (not for --fast or live cameras).
    // `start_error`: why the camera could not be opened at start (it is not there); the thread begins by
    // re-opening it with backoff. Empty: the source is open.
    // `control`: where camera control writes (exposure, gain) arrive; the thread applies them between reads.
    CaptureThread(FrameSource& source, Mailbox<Frame>& mailbox, bool paced, long max_frames,
                  std::string start_error = {}, ControlState* control = nullptr);
    ~CaptureThread();
    void stop();
    const CaptureStats& stats() const { return stats_; }
    // While the camera is lost: why the last re-open failed (empty when none failed yet or it is back).
    std::string last_error() const {
        std::lock_guard<std::mutex> lock(error_mutex_);
        return last_error_;
    }

private:
    void run();
    void reopen();
    void serve_controls();

    FrameSource& source_;
    Mailbox<Frame>& mailbox_;
    bool paced_;
    long max_frames_;
    bool start_lost_;
    ControlState* control_;
    std::atomic<bool> stop_{false};
    CaptureStats stats_;
    mutable std::mutex error_mutex_;
    std::string last_error_;
    std::thread thread_;
};

}  // namespace ranged
