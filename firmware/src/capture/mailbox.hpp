// A one-slot mailbox between a capture thread and the processing thread.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <optional>

namespace ranged {

enum class MailboxPolicy {
    // Live cameras: a stale frame is worse than a dropped one, so a new frame replaces an unread one.
    Newest,
    // Files: every frame is processed; the producer waits for the slot to empty.
    Lossless,
};

enum class TakeStatus { Item, Timeout, Closed };

template <class T>
class Mailbox {
public:
    explicit Mailbox(MailboxPolicy policy) : policy_(policy) {}

    // Returns false when the mailbox was closed (the item is discarded).
    bool put(T item) {
        std::unique_lock<std::mutex> lock(mutex_);
        if (policy_ == MailboxPolicy::Lossless) {
            space_.wait(lock, [&] { return !slot_ || closed_; });
        }
        if (closed_) return false;
        if (slot_) ++dropped_;
        slot_ = std::move(item);
        ++put_count_;
        lock.unlock();
        ready_.notify_one();
        return true;
    }

    // Waits up to `timeout` for an item. After close(), items already in the slot are still delivered.
    TakeStatus take(T& out, std::chrono::milliseconds timeout) {
        std::unique_lock<std::mutex> lock(mutex_);
        if (!ready_.wait_for(lock, timeout, [&] { return slot_.has_value() || closed_; })) return TakeStatus::Timeout;
        if (!slot_) return TakeStatus::Closed;
        out = std::move(*slot_);
        slot_.reset();
        lock.unlock();
        space_.notify_one();
        return TakeStatus::Item;
    }

    void close() {
        {
            std::lock_guard<std::mutex> lock(mutex_);
            closed_ = true;
        }
        ready_.notify_all();
        space_.notify_all();
    }

    uint64_t dropped() const {
        std::lock_guard<std::mutex> lock(mutex_);
        return dropped_;
    }
    uint64_t put_count() const {
        std::lock_guard<std::mutex> lock(mutex_);
        return put_count_;
    }

private:
    const MailboxPolicy policy_;
    mutable std::mutex mutex_;
    std::condition_variable ready_, space_;
    std::optional<T> slot_;
    bool closed_ = false;
    uint64_t dropped_ = 0;
    uint64_t put_count_ = 0;
};

}  // namespace ranged
