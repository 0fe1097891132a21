// The bounded writer behind the serial and JSON-lines sinks: the writes happen on its own thread; a slow
// output costs lines (lossy, counted) or makes the producer wait (lossless, recordings); a dead one is reported.
// Outputs are pipes whose read end the test controls: left unread, a pipe shrunk to one page holds a
// writer inside write(2) for as long as the test likes, which makes the queue's state exact.
#include <gtest/gtest.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <fcntl.h>
#include <poll.h>
#include <string>
#include <sys/ioctl.h>
#include <thread>
#include <unistd.h>

#include "io/line_writer.hpp"

using namespace ranged;
using namespace std::chrono_literals;

namespace {

struct Pipe {
    int r = -1, w = -1;
    Pipe() {
        int fds[2];
        if (::pipe2(fds, O_CLOEXEC) == 0) r = fds[0], w = fds[1];
    }
    ~Pipe() {
        close_read();
        close_write();
    }
    Pipe(const Pipe&) = delete;
    Pipe& operator=(const Pipe&) = delete;
    void close_read() {
        if (r >= 0) ::close(r);
        r = -1;
    }
    void close_write() {
        if (w >= 0) ::close(w);
        w = -1;
    }
    // The pipe's capacity made as small as the kernel allows (a page); returns it in bytes.
    size_t shrink() const {
        const int n = ::fcntl(w, F_SETPIPE_SZ, 4096);
        return n > 0 ? static_cast<size_t>(n) : 0;
    }
    size_t unread() const {
        int n = 0;
        return ::ioctl(r, FIONREAD, &n) == 0 && n > 0 ? static_cast<size_t>(n) : 0;
    }
};

// Closes the read end when it leaves scope. Declared after the writer (so destroyed before it), it turns a
// writer stuck on a full pipe into one that fails fast, so a failing assertion ends the test, not hangs it.
struct CloseReadOnExit {
    Pipe& pipe;
    ~CloseReadOnExit() { pipe.close_read(); }
};

// Joins on scope exit; declared before CloseReadOnExit, a thread waiting on the writer is released first.
struct Joined {
    std::thread thread;
    ~Joined() {
        if (thread.joinable()) thread.join();
    }
};

template <class Pred>
bool wait_until(Pred pred, std::chrono::milliseconds limit = 10s) {
    const auto deadline = std::chrono::steady_clock::now() + limit;
    while (!pred()) {
        if (std::chrono::steady_clock::now() > deadline) return false;
        std::this_thread::sleep_for(1ms);
    }
    return true;
}

// Reads until `want` bytes have arrived, the writer's end closes, or the deadline passes.
std::string read_bytes(int fd, size_t want, std::chrono::milliseconds limit = 10s) {
    const auto deadline = std::chrono::steady_clock::now() + limit;
    std::string out;
    char buf[4096];
    while (out.size() < want && std::chrono::steady_clock::now() < deadline) {
        pollfd p{fd, POLLIN, 0};
        if (::poll(&p, 1, 50) <= 0) continue;
        const ssize_t n = ::read(fd, buf, sizeof buf);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) break;
        out.append(buf, static_cast<size_t>(n));
    }
    return out;
}

// Everything left in the pipe once its write end is closed.
std::string read_to_eof(int fd) { return read_bytes(fd, std::string::npos); }

// The daemon ignores SIGPIPE (main.cpp) so that a closed reader is a failed write; the tests must too.
class LineWriterTest : public ::testing::Test {
protected:
    void SetUp() override {
        struct sigaction ignore {};
        ignore.sa_handler = SIG_IGN;
        sigemptyset(&ignore.sa_mask);
        ASSERT_EQ(::sigaction(SIGPIPE, &ignore, &saved_), 0);
        ASSERT_GE(pipe_.r, 0);
        capacity_ = pipe_.shrink();
        ASSERT_GT(capacity_, 0u);
        // Longer than the pipe holds: the writer is stuck in its write(2) until the test reads.
        big_ = std::string(2 * capacity_, 'B') + "\n";
    }
    void TearDown() override { ::sigaction(SIGPIPE, &saved_, nullptr); }

    // Pushes the big line and waits until the writer thread has taken it and is blocked writing it: from
    // then on nothing leaves the queue until the test reads.
    void jam(LineWriter& w) {
        w.push(big_);
        ASSERT_TRUE(wait_until([&] { return pipe_.unread() > 0; })) << "the writer never started writing";
    }

    struct sigaction saved_ {};
    Pipe pipe_;
    size_t capacity_ = 0;
    std::string big_;
};

}  // namespace

TEST_F(LineWriterTest, WritesEveryLineInOrderAndCountsThem) {
    std::string expected;
    {
        LineWriter w(pipe_.w, 16, false, false);
        for (int i = 0; i < 10; ++i) {
            const std::string line = "line " + std::to_string(i) + "\n";
            expected += line;
            w.push(line);
        }
        w.finish();
        const SinkStats s = w.stats();
        EXPECT_EQ(s.written, 10u);
        EXPECT_EQ(s.dropped, 0u);
        EXPECT_FALSE(s.failed);
    }
    pipe_.close_write();
    EXPECT_EQ(read_to_eof(pipe_.r), expected);
}

TEST_F(LineWriterTest, ALineLongerThanTheOutputTakesIsWrittenWhole) {
    // The writer loops over partial writes: a line never arrives cut, even when the pipe takes a page at a time.
    LineWriter w(pipe_.w, 4, true, false);
    CloseReadOnExit guard{pipe_};
    w.push(big_);
    w.push("after\n");
    EXPECT_EQ(read_bytes(pipe_.r, big_.size() + 6), big_ + "after\n");
    w.finish();
    EXPECT_EQ(w.stats().written, 2u);
}

TEST_F(LineWriterTest, LossyDropsWhenFullWithoutBlocking) {
    LineWriter w(pipe_.w, 4, false, false);
    CloseReadOnExit guard{pipe_};
    ASSERT_NO_FATAL_FAILURE(jam(w));
    // The writer is stuck on the big line: four lines fill the queue, the next six are dropped at once.
    // Every push returns while the output is stuck: that is what keeps the frame loop running.
    for (int i = 0; i < 4; ++i) w.push("kept " + std::to_string(i) + "\n");
    for (int i = 0; i < 6; ++i) w.push("lost " + std::to_string(i) + "\n");
    SinkStats s = w.stats();
    EXPECT_EQ(s.dropped, 6u);
    EXPECT_EQ(s.written, 0u);
    EXPECT_FALSE(s.failed);  // a slow output is not a failed one

    const std::string expected = big_ + "kept 0\nkept 1\nkept 2\nkept 3\n";
    EXPECT_EQ(read_bytes(pipe_.r, expected.size()), expected);
    w.finish();
    s = w.stats();
    EXPECT_EQ(s.written, 5u);
    EXPECT_EQ(s.dropped, 6u);
    EXPECT_FALSE(s.failed);
}

TEST_F(LineWriterTest, LossyRecoversOnceTheReaderCatchesUp) {
    LineWriter w(pipe_.w, 1, false, false);
    CloseReadOnExit guard{pipe_};
    ASSERT_NO_FATAL_FAILURE(jam(w));
    w.push("queued\n");
    w.push("dropped\n");
    const std::string first = big_ + "queued\n";
    ASSERT_EQ(read_bytes(pipe_.r, first.size()), first);
    // The queue is empty again once both are written: a new line is kept, not dropped.
    ASSERT_TRUE(wait_until([&] { return w.stats().written == 2; }));
    w.push("later\n");
    EXPECT_EQ(read_bytes(pipe_.r, 6), "later\n");
    w.finish();
    EXPECT_EQ(w.stats().written, 3u);
    EXPECT_EQ(w.stats().dropped, 1u);
}

TEST_F(LineWriterTest, LossyUnderLoadDeliversWholeLinesInOrder) {
    // A reader that keeps up only sometimes: how many lines are dropped depends on the scheduler, but every
    // line is either written whole (in order) or counted as dropped, never half of one.
    std::string received;
    Joined reader{std::thread([&] { received = read_to_eof(pipe_.r); })};
    const int n = 3000;
    SinkStats s;
    {
        LineWriter w(pipe_.w, 2, false, true);  // owns the write end: its close ends the reader
        pipe_.w = -1;
        for (int i = 0; i < n; ++i) w.push(std::to_string(i) + "\n");
        w.finish();
        s = w.stats();
    }
    reader.thread.join();
    EXPECT_EQ(s.written + s.dropped, static_cast<uint64_t>(n));
    EXPECT_FALSE(s.failed);
    uint64_t lines = 0;
    long last = -1;
    size_t start = 0;
    for (size_t nl = received.find('\n'); nl != std::string::npos; nl = received.find('\n', start)) {
        const long v = std::stol(received.substr(start, nl - start));
        EXPECT_GT(v, last);
        last = v;
        ++lines;
        start = nl + 1;
    }
    EXPECT_EQ(start, received.size());  // no partial line at the end
    EXPECT_EQ(lines, s.written);
}

TEST_F(LineWriterTest, LosslessWaitsForRoomInsteadOfDropping) {
    LineWriter w(pipe_.w, 2, true, false);
    std::atomic<bool> done{false};
    Joined producer;
    CloseReadOnExit guard{pipe_};
    ASSERT_NO_FATAL_FAILURE(jam(w));
    w.push("q0\n");
    w.push("q1\n");  // the queue is full now
    producer.thread = std::thread([&] {
        for (int i = 2; i < 8; ++i) w.push("q" + std::to_string(i) + "\n");
        done = true;
    });
    // Nothing has been read, so the producer cannot be past its first push. (This check cannot fail
    // spuriously: with a correct writer `done` is false here whatever the scheduling.)
    EXPECT_FALSE(done);
    EXPECT_EQ(w.stats().dropped, 0u);

    std::string expected = big_;
    for (int i = 0; i < 8; ++i) expected += "q" + std::to_string(i) + "\n";
    EXPECT_EQ(read_bytes(pipe_.r, expected.size()), expected);
    ASSERT_TRUE(wait_until([&] { return done.load(); }));
    w.finish();
    const SinkStats s = w.stats();
    EXPECT_EQ(s.written, 9u);
    EXPECT_EQ(s.dropped, 0u);
    EXPECT_FALSE(s.failed);
}

TEST_F(LineWriterTest, LosslessKeepsEveryLineInOrderUnderLoad) {
    std::string received;
    Joined reader{std::thread([&] { received = read_to_eof(pipe_.r); })};
    const int n = 3000;
    std::string expected;
    SinkStats s;
    {
        LineWriter w(pipe_.w, 3, true, true);
        pipe_.w = -1;
        for (int i = 0; i < n; ++i) {
            const std::string line = std::to_string(i) + "\n";
            expected += line;
            w.push(line);
        }
        w.finish();
        s = w.stats();
    }
    reader.thread.join();
    EXPECT_EQ(s.written, static_cast<uint64_t>(n));
    EXPECT_EQ(s.dropped, 0u);
    EXPECT_EQ(received, expected);
}

TEST_F(LineWriterTest, FinishReleasesABlockedLosslessProducer) {
    // At shutdown a producer waiting for room must not wait for an output that may never drain: finish()
    // wakes it and what it could not queue is dropped, while what was queued is still written.
    LineWriter w(pipe_.w, 2, true, false);
    std::atomic<bool> done{false};
    Joined producer, finisher;
    CloseReadOnExit guard{pipe_};
    ASSERT_NO_FATAL_FAILURE(jam(w));
    w.push("q0\n");
    w.push("q1\n");
    producer.thread = std::thread([&] {
        for (int i = 0; i < 3; ++i) w.push("late\n");
        done = true;
    });
    finisher.thread = std::thread([&] { w.finish(); });
    // The writer is still stuck (nothing read), yet the producer gets free.
    ASSERT_TRUE(wait_until([&] { return done.load(); })) << "finish() left the producer waiting";
    EXPECT_EQ(w.stats().dropped, 3u);

    const std::string expected = big_ + "q0\nq1\n";
    EXPECT_EQ(read_bytes(pipe_.r, expected.size()), expected);
    finisher.thread.join();
    const SinkStats s = w.stats();
    EXPECT_EQ(s.written, 3u);
    EXPECT_EQ(s.dropped, 3u);
}

TEST_F(LineWriterTest, DestructionWritesWhatIsQueued) {
    std::string expected;
    {
        LineWriter w(pipe_.w, 64, false, false);
        for (int i = 0; i < 50; ++i) {
            w.push("x\n");  // 100 bytes in all: fits the pipe, no reader needed
            expected += "x\n";
        }
    }
    pipe_.close_write();
    EXPECT_EQ(read_to_eof(pipe_.r), expected);
}

TEST_F(LineWriterTest, PushAfterFinishIsDroppedAndDoesNotBlock) {
    LineWriter w(pipe_.w, 4, true, false);
    w.push("before\n");
    w.finish();
    w.push("after\n");  // lossless, but there is no writer left to make room: must return
    w.finish();         // a second finish (the destructor's) is harmless
    const SinkStats s = w.stats();
    EXPECT_EQ(s.written, 1u);
    EXPECT_EQ(s.dropped, 1u);
    pipe_.close_write();
    EXPECT_EQ(read_to_eof(pipe_.r), "before\n");
}

TEST_F(LineWriterTest, AClosedReaderIsAFailureCountedAndLoggedOnce) {
    pipe_.close_read();
    ::testing::internal::CaptureStderr();
    SinkStats s;
    {
        LineWriter w(pipe_.w, 8, false, false);
        for (int i = 0; i < 5; ++i) w.push("line\n");
        w.finish();
        s = w.stats();
    }
    const std::string log = ::testing::internal::GetCapturedStderr();
    EXPECT_EQ(s.written, 0u);
    EXPECT_EQ(s.dropped, 5u);
    EXPECT_TRUE(s.failed);
    // One message for the failure, not one per line (the journal would fill at the frame rate).
    const size_t first = log.find("write failed: Broken pipe");
    EXPECT_NE(first, std::string::npos) << log;
    EXPECT_EQ(log.find("write failed", first + 1), std::string::npos) << log;
}

TEST_F(LineWriterTest, AReaderThatGoesAwayLaterIsAFailureToo) {
    LineWriter w(pipe_.w, 8, false, false);
    w.push("one\n");
    ASSERT_EQ(read_bytes(pipe_.r, 4), "one\n");
    ASSERT_TRUE(wait_until([&] { return w.stats().written == 1; }));
    EXPECT_FALSE(w.stats().failed);
    pipe_.close_read();
    ::testing::internal::CaptureStderr();
    w.push("two\n");
    w.finish();
    ::testing::internal::GetCapturedStderr();
    const SinkStats s = w.stats();
    EXPECT_EQ(s.written, 1u);
    EXPECT_EQ(s.dropped, 1u);
    EXPECT_TRUE(s.failed);
}

TEST_F(LineWriterTest, ClosesTheDescriptorOnlyWhenItOwnsIt) {
    {
        LineWriter w(pipe_.w, 4, false, false);
        w.push("a\n");
    }
    // Not owned: the descriptor is still ours and still open.
    EXPECT_EQ(::write(pipe_.w, "b\n", 2), 2);
    {
        LineWriter w(pipe_.w, 4, false, true);
        pipe_.w = -1;  // the writer closes it now
        w.push("c\n");
    }
    // Owned and closed: the reader sees the end of the stream after the last line (no copy is left open).
    EXPECT_EQ(read_to_eof(pipe_.r), "a\nb\nc\n");
}
