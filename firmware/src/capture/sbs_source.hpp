// sbs: one side-by-side stereo frame split into left | right.
#pragma once

#include <memory>

#include "capture/source.hpp"

namespace ranged {

class SideBySideSource : public FrameSource {
public:
    explicit SideBySideSource(std::unique_ptr<FrameSource> inner) : inner_(std::move(inner)) {}
    bool open(std::string& error) override { return inner_->open(error); }
    void close() override { inner_->close(); }
    uint64_t driver_drops() const override { return inner_->driver_drops(); }
    ReadStatus read(Frame& frame) override;
    bool live() const override { return inner_->live(); }
    double fps() const override { return inner_->fps(); }
    std::string describe() const override { return "sbs:" + inner_->describe(); }
    std::optional<std::string> set_controls(const CameraControls& c) override { return inner_->set_controls(c); }
    std::optional<std::string> check_controls(const CameraControls& c) override { return inner_->check_controls(c); }
    std::string failure() const override { return inner_->failure(); }
    bool absent() const override { return inner_->absent(); }

private:
    std::unique_ptr<FrameSource> inner_;
};

}  // namespace ranged
