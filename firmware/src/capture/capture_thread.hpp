// One thread per source: reads frames, stamps their arrival, and hands them to the mailbox.
#pragma once

#include <atomic>
#include <memory>
#include <thread>

#include "capture/mailbox.hpp"
#include "capture/source.hpp"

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
    CaptureThread(FrameSource& source, Mailbox<Frame>& mailbox, bool paced, long max_frames);
    ~CaptureThread();
    void stop();
    const CaptureStats& stats() const { return stats_; }

private:
    void run();
    void reopen();

    FrameSource& source_;
    Mailbox<Frame>& mailbox_;
    bool paced_;
    long max_frames_;
    std::atomic<bool> stop_{false};
    CaptureStats stats_;
    std::thread thread_;
};

}  // namespace ranged
