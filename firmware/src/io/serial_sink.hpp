// Serial report line: $RNG sentences or JSON records on a tty, at most one per interval_ms.
#pragma once

#include <memory>

#include "io/line_writer.hpp"
#include "config/config.hpp"
#include "io/sink.hpp"

namespace ranged {

class SerialSink : public Sink {
public:
    // Throws std::runtime_error naming the device at start-up when it cannot be opened.
    SerialSink(const SerialConfig& config, bool lossless);
    std::string name() const override { return "serial"; }
    void publish(const Report& report) override;
    void finish() override { writer_->finish(); }
    SinkStats stats() const override { return writer_->stats(); }

private:
    SerialConfig config_;
    std::unique_ptr<LineWriter> writer_;
    double last_sent_s_ = -1e9;
};

}  // namespace ranged
