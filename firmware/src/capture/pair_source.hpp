// Two sources as one stereo pair (--left/--right). Recordings are paired frame by frame; live cameras
// by their driver timestamps (CLOCK_MONOTONIC, docs/architecture.md): a pair whose stamps differ by more than half
// a frame period is not a pair, the older frame is dropped (and counted) and its side read again.
#pragma once

#include <memory>

#include "capture/source.hpp"

namespace ranged {

class PairSource : public FrameSource {
public:
    PairSource(std::unique_ptr<FrameSource> left, std::unique_ptr<FrameSource> right)
        : left_(std::move(left)), right_(std::move(right)) {}
    bool open(std::string& error) override;
    void close() override {
        left_->close();
        right_->close();
    }
    ReadStatus read(Frame& frame) override;
    bool live() const override { return left_->live() || right_->live(); }
    double fps() const override { return left_->fps(); }
    std::string describe() const override { return "pair(" + left_->describe() + ", " + right_->describe() + ")"; }
    // Both cameras alike, so the pair's images stay matched in brightness (block matching compares them).
    // Both are checked before either is set: one camera changed and the other refused would leave the pair
    // unmatched.
    std::optional<std::string> check_controls(const CameraControls& c) override {
        if (auto why = left_->check_controls(c)) return "left: " + *why;
        if (auto why = right_->check_controls(c)) return "right: " + *why;
        return std::nullopt;
    }
    std::optional<std::string> set_controls(const CameraControls& c) override {
        if (auto why = check_controls(c)) return why;
        if (auto why = left_->set_controls(c)) return "left: " + *why;
        if (auto why = right_->set_controls(c)) return "right: " + *why;
        return std::nullopt;
    }
    uint64_t driver_drops() const override { return left_->driver_drops() + right_->driver_drops() + unpaired_; }
    bool absent() const override { return absent_; }
    std::string failure() const override {
        const std::string l = left_->failure(), r = right_->failure();
        return l.empty() ? r : r.empty() ? l : l + "; " + r;
    }

private:
    ReadStatus read_live(Frame& frame);

    std::unique_ptr<FrameSource> left_, right_;
    bool absent_ = false;  // the side that failed to open is not there
    uint64_t unpaired_ = 0;
    int64_t index_ = 0;
};

}  // namespace ranged
