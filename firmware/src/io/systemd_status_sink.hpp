// STATUS= for systemctl status, once a second, from frames and idle reports alike (a lost camera shows
// there too): frames per second over the last second, the nearest distance, the faults.
#pragma once

#include "common/clock.hpp"
#include "io/sink.hpp"

namespace ranged {

class SystemdStatusSink : public Sink {
public:
    std::string name() const override { return "systemd-status"; }
    void publish(const Report& report) override { post(report); }
    void publish_idle(const Report& report) override { post(report); }
    SinkStats stats() const override { return stats_; }

private:
    void post(const Report& report);
    Clock::time_point last_ = Clock::now();
    uint64_t last_processed_ = 0;
    SinkStats stats_;
};

}  // namespace ranged
