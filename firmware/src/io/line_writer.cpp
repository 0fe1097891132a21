// Blocking writes happen here, on the writer's own thread; the frame loop only queues. A write that fails
// (a full disk, a closed terminal) drops that line, counts it and marks the writer failed (fault sink_failed
// with the reason) until a later line is written; the frame loop never waits for it.
#include "io/line_writer.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <algorithm>
#include <cstring>

#include "common/log.hpp"

namespace ranged {

LineWriter::LineWriter(int fd, size_t capacity, bool lossless, bool owns_fd, Rotation rotation)
    : fd_(fd), rotation_(std::move(rotation)), capacity_(capacity), lossless_(lossless), owns_fd_(owns_fd) {
    struct stat st{};
    if (::fstat(fd_, &st) == 0 && S_ISREG(st.st_mode)) {
        regular_file_ = true;
        size_bytes_ = static_cast<uint64_t>(st.st_size);
    }
    if (!regular_file_) rotation_.max_bytes = 0;  // /dev/stdout, a pipe, a terminal: nothing to rotate
    thread_ = std::thread([this] { run(); });
}

LineWriter::~LineWriter() {
    finish();
    if (owns_fd_ && fd_ >= 0) ::close(fd_);
}

void LineWriter::push(std::string line) {
    std::unique_lock<std::mutex> lock(mutex_);
    if (lossless_) space_.wait(lock, [&] { return queue_.size() < capacity_ || stopping_; });
    if (stopping_ || queue_.size() >= capacity_) {
        ++stats_.dropped;
        return;
    }
    queue_.push_back(std::move(line));
    lock.unlock();
    cv_.notify_one();
}

void LineWriter::finish() {
    {
        std::lock_guard<std::mutex> lock(mutex_);
        if (stopping_ && !thread_.joinable()) return;
        stopping_ = true;
    }
    cv_.notify_all();
    space_.notify_all();
    if (thread_.joinable()) thread_.join();
}

SinkStats LineWriter::stats() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return stats_;
}

bool LineWriter::rotate_files(const Rotation& r, std::string& error) {
    if (r.max_files <= 1) {
        // Nothing kept: the live file starts again empty.
        if (::truncate(r.path.c_str(), 0) != 0 && errno != ENOENT) {
            error = r.path + ": cannot truncate: " + std::strerror(errno);
            return false;
        }
        return true;
    }
    const std::string oldest = r.path + "." + std::to_string(r.max_files - 1);
    if (::unlink(oldest.c_str()) != 0 && errno != ENOENT) {
        error = oldest + ": cannot remove: " + std::strerror(errno);
        return false;
    }
    for (int k = r.max_files - 2; k >= 0; --k) {
        const std::string from = k == 0 ? r.path : r.path + "." + std::to_string(k);
        const std::string to = r.path + "." + std::to_string(k + 1);
        if (::rename(from.c_str(), to.c_str()) != 0 && errno != ENOENT) {
            error = from + ": cannot rename to " + to + ": " + std::strerror(errno);
            return false;
        }
    }
    return true;
}

void LineWriter::rotate() {
    // The new file is made first, under a temporary name: when it cannot be made (no inodes, no file handles)
    // nothing has been renamed, and records go on into the current file.
    const std::string fresh = rotation_.path + ".new";
    std::string error;
    const int fd = ::open(fresh.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd < 0) {
        error = fresh + ": cannot open for writing: " + std::strerror(errno);
    } else if (!rotate_files(rotation_, error) || ::rename(fresh.c_str(), rotation_.path.c_str()) != 0) {
        if (error.empty()) error = fresh + ": cannot rename to " + rotation_.path + ": " + std::strerror(errno);
        ::close(fd);
        ::unlink(fresh.c_str());
    } else {
        if (owns_fd_) ::close(fd_);
        fd_ = fd;
        owns_fd_ = true;
        size_bytes_ = 0;
        retry_rotation_at_ = 0;
        return;
    }
    // Keep appending to the file we have (a record kept past the size beats a record lost); try again once
    // the file has grown by another quarter of max_bytes, not on every line.
    retry_rotation_at_ = size_bytes_ + std::max<uint64_t>(rotation_.max_bytes / 4, 1);
    std::string said;
    {
        std::lock_guard<std::mutex> lock(mutex_);
        if (stats_.why != error) said = "rotation failed: " + error + "; writing on to the current file";
        stats_.why = error;
    }
    if (!said.empty()) log::warn(said);
}

bool LineWriter::write_line(const std::string& line, std::string& why) {
    if (rotation_.max_bytes > 0 && size_bytes_ > 0 && size_bytes_ + line.size() > rotation_.max_bytes &&
        size_bytes_ >= retry_rotation_at_)
        rotate();
    size_t off = 0;
    while (off < line.size()) {
        const ssize_t n = ::write(fd_, line.data() + off, line.size() - off);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) {
            const int e = errno;
            why = n == 0 ? "wrote nothing" : std::strerror(e);
            // A line cut short by a full disk is taken back, so the file holds whole records only. Only in a file
            // this writer made and writes alone: a shared one (stdout redirected) may hold others' lines.
            if (regular_file_ && owns_fd_ && off > 0 && ::ftruncate(fd_, static_cast<off_t>(size_bytes_)) == 0)
                ::lseek(fd_, static_cast<off_t>(size_bytes_), SEEK_SET);
            return false;
        }
        off += static_cast<size_t>(n);
    }
    size_bytes_ += line.size();
    return true;
}

void LineWriter::run() {
    for (;;) {
        std::string line;
        {
            std::unique_lock<std::mutex> lock(mutex_);
            cv_.wait(lock, [&] { return !queue_.empty() || stopping_; });
            if (queue_.empty()) return;
            line = std::move(queue_.front());
            queue_.pop_front();
        }
        space_.notify_one();
        std::string why;
        const bool ok = write_line(line, why);
        // Logged after the lock is released: a blocked journal must not hold the producer (the frame loop).
        std::string said;
        bool said_error = false;
        {
            std::lock_guard<std::mutex> lock(mutex_);
            if (ok) {
                ++stats_.written;
                if (stats_.failed) {
                    said = (rotation_.path.empty() ? std::string("output") : rotation_.path) + ": writing again after " +
                           std::to_string(failed_lines_) + " lines were not written";
                    stats_.failed = false;
                    stats_.why.clear();
                }
                failed_lines_ = 0;
            } else {
                ++stats_.dropped;
                ++failed_lines_;
                const std::string what = (rotation_.path.empty() ? std::string() : rotation_.path + ": ") + why;
                if (!stats_.failed) {
                    said = "write failed: " + what + "; lines are dropped and counted until a write succeeds";
                    said_error = true;
                }
                stats_.failed = true;
                stats_.why = what + "; " + std::to_string(failed_lines_) + " not written";
            }
        }
        if (!said.empty()) {
            if (said_error) log::error(said);
            else log::info(said);
        }
    }
}

}  // namespace ranged
