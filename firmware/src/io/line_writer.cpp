// Blocking writes happen here, on the writer's own thread; the frame loop only queues.
#include "io/line_writer.hpp"

#include <cerrno>
#include <unistd.h>

#include "common/log.hpp"

namespace ranged {

LineWriter::LineWriter(int fd, size_t capacity, bool lossless, bool owns_fd)
    : fd_(fd), capacity_(capacity), lossless_(lossless), owns_fd_(owns_fd), thread_([this] { run(); }) {}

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
        size_t off = 0;
        bool ok = true;
        while (off < line.size()) {
            const ssize_t n = ::write(fd_, line.data() + off, line.size() - off);
            if (n < 0 && errno == EINTR) continue;
            if (n <= 0) {
                ok = false;
                break;
            }
            off += static_cast<size_t>(n);
        }
        std::lock_guard<std::mutex> lock(mutex_);
        if (ok) {
            ++stats_.written;
        } else {
            ++stats_.dropped;
            if (!stats_.failed) log::error("write failed: " + std::string(std::strerror(errno)));
            stats_.failed = true;
        }
    }
}

}  // namespace ranged
