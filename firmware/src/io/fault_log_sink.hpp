// The fault log: one line per fault raised or cleared (the journal then tells a technician what happened
// and when), and a rate-limited warning while frames are stale.
#pragma once

#include "io/sink.hpp"

namespace ranged {

class FaultLogSink : public Sink {
public:
    explicit FaultLogSink(int stale_ms) : stale_ms_(stale_ms) {}
    std::string name() const override { return "fault-log"; }
    void publish(const Report& report) override;
    void publish_idle(const Report& report) override;
    SinkStats stats() const override { return stats_; }

private:
    void log_changes(const Report& report);
    int stale_ms_;
    FaultBits logged_ = 0;
    SinkStats stats_;
};

}  // namespace ranged
