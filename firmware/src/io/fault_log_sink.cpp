#include "io/fault_log_sink.hpp"

#include "common/log.hpp"

namespace ranged {

void FaultLogSink::log_changes(const Report& r) {
    if (r.faults == logged_) return;
    for (const auto& info : kFaultTable) {
        const FaultBits b = fault_bit(info.fault);
        if ((r.faults & b) && !(logged_ & b)) {
            const std::string why = cause_of(r.fault_causes, info.fault);
            log::warn("fault raised: " + std::string(info.code) + " (" + info.meaning + ") at frame " +
                      std::to_string(r.frame) + (why != info.meaning ? ": " + why : std::string()));
        }
        if (!(r.faults & b) && (logged_ & b))
            log::info("fault cleared: " + std::string(info.code) + " at frame " + std::to_string(r.frame));
    }
    logged_ = r.faults;
    ++stats_.written;
}

void FaultLogSink::publish(const Report& r) { log_changes(r); }

void FaultLogSink::publish_idle(const Report& r) {
    log_changes(r);
    if (r.faults & fault_bit(Fault::StaleFrames))
        log::rate_limited(log::Level::Warn, "stale",
                          "no frame for " + std::to_string(stale_ms_) + " ms (fault stale_frames)");
}

}  // namespace ranged
