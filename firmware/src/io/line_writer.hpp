// A writer thread with a bounded queue of text lines, so slow outputs never block the frame loop.
#pragma once

#include <condition_variable>
#include <deque>
#include <mutex>
#include <string>
#include <thread>

#include "io/sink.hpp"

namespace ranged {

class LineWriter {
public:
    // `lossless`: the producer waits instead of dropping (recordings: every record is kept).
    LineWriter(int fd, size_t capacity, bool lossless, bool owns_fd);
    ~LineWriter();
    LineWriter(const LineWriter&) = delete;
    LineWriter& operator=(const LineWriter&) = delete;

    void push(std::string line);
    void finish();  // writes what is queued, then stops the thread
    SinkStats stats() const;

private:
    void run();

    int fd_;
    size_t capacity_;
    bool lossless_;
    bool owns_fd_;
    mutable std::mutex mutex_;
    std::condition_variable cv_, space_;
    std::deque<std::string> queue_;
    bool stopping_ = false;
    SinkStats stats_;
    std::thread thread_;
};

}  // namespace ranged
