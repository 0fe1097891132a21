// A writer thread with a bounded queue of text lines, so slow outputs never block the frame loop.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <mutex>
#include <string>
#include <thread>

#include "io/sink.hpp"

namespace ranged {

// A file that is rotated by size, as logrotate numbers them: PATH is the live file, PATH.1 the newest
// rotated one, PATH.(max_files - 1) the oldest; older ones are removed.
struct Rotation {
    std::string path;
    uint64_t max_bytes = 0;  // 0: never rotated
    int max_files = 1;       // the live file included
};

class LineWriter {
public:
    // `lossless`: the producer waits instead of dropping (recordings: every record is kept).
    // `rotation`: FD is the regular file rotation.path, rotated by size; a line is never split between files.
    LineWriter(int fd, size_t capacity, bool lossless, bool owns_fd, Rotation rotation = {});
    ~LineWriter();
    LineWriter(const LineWriter&) = delete;
    LineWriter& operator=(const LineWriter&) = delete;

    void push(std::string line);
    void finish();  // writes what is queued, then stops the thread
    SinkStats stats() const;

    // Renames PATH.k to PATH.(k+1), down to PATH to PATH.1, removing the oldest. Also used at start, so that
    // a restart keeps the last run's records instead of truncating them.
    static bool rotate_files(const Rotation& r, std::string& error);

private:
    void run();
    bool write_line(const std::string& line, std::string& why);
    void rotate();

    int fd_;
    Rotation rotation_;
    bool regular_file_ = false;  // a failed write is cut back to the line's start (no half record in the file)
    uint64_t size_bytes_ = 0;    // the live file's length, lines only
    uint64_t retry_rotation_at_ = 0;  // after a failed rotation: the length at which it is tried again
    size_t capacity_;
    bool lossless_;
    bool owns_fd_;
    mutable std::mutex mutex_;
    std::condition_variable cv_, space_;
    std::deque<std::string> queue_;
    bool stopping_ = false;
    SinkStats stats_;
    uint64_t failed_lines_ = 0;  // lines lost since the last that was written
    std::thread thread_;
};

}  // namespace ranged
