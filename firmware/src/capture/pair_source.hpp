// Two sources as one stereo pair (--left/--right). Recordings are paired frame by frame.
#pragma once

#include <memory>

#include "capture/source.hpp"

namespace ranged {

class PairSource : public FrameSource {
public:
    PairSource(std::unique_ptr<FrameSource> left, std::unique_ptr<FrameSource> right)
        : left_(std::move(left)), right_(std::move(right)) {}
    bool open(std::string& error) override;
    ReadStatus read(Frame& frame) override;
    bool live() const override { return left_->live() || right_->live(); }
    double fps() const override { return left_->fps(); }
    std::string describe() const override { return "pair(" + left_->describe() + ", " + right_->describe() + ")"; }

private:
    std::unique_ptr<FrameSource> left_, right_;
};

}  // namespace ranged
