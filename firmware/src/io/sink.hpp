// The one small interface every output implements; the frame loop fans each Report out to all of them.
#pragma once

#include <cstdint>
#include <string>

#include "common/report.hpp"

namespace ranged {

struct SinkStats {
    uint64_t written = 0;
    uint64_t dropped = 0;  // records a sink could not keep up with
    bool failed = false;
    std::string why;  // while failed: what failed, for the fault's cause ("/var/log/r.jsonl: No space left on device")
};

class Sink {
public:
    virtual ~Sink() = default;
    virtual std::string name() const = 0;
    // Called once per processed frame. Must not block the frame loop (a live source) for long.
    virtual void publish(const Report& report) = 0;
    // Called when no frame arrived for a while: state sinks (GPIO, Modbus) follow the faults.
    virtual void publish_idle(const Report&) {}
    // Flush and stop; called once before exit.
    virtual void finish() {}
    virtual SinkStats stats() const = 0;
};

// Null variant: for tests and for measuring the frame loop without outputs.
class NullSink : public Sink {
public:
    std::string name() const override { return "null"; }
    void publish(const Report&) override { ++stats_.written; }
    SinkStats stats() const override { return stats_; }

private:
    SinkStats stats_;
};

}  // namespace ranged
