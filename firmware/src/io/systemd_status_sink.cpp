#include "io/systemd_status_sink.hpp"

#include <cstdio>

#include "app/notify.hpp"
#include "common/text.hpp"

namespace ranged {

void SystemdStatusSink::post(const Report& r) {
    const auto now = Clock::now();
    if (now - last_ < std::chrono::seconds(1)) return;
    const double secs = std::chrono::duration<double>(now - last_).count();
    const double fps = static_cast<double>(r.frames_processed - last_processed_) / secs;
    last_ = now;
    last_processed_ = r.frames_processed;
    // Each active fault with its cause: `systemctl status ranged` then says why, not only what.
    std::string codes;
    for (const auto& info : kFaultTable)
        if (r.faults & fault_bit(info.fault))
            codes += (codes.empty() ? "" : "; ") + std::string(info.code) + " (" + cause_of(r.fault_causes, info.fault) + ")";
    notify::status(fixed(fps, 1) + " fps, nearest " + (r.nearest_m ? fixed(*r.nearest_m, 3) + " m" : std::string("none")) +
                   ", faults " + (codes.empty() ? std::string("none") : codes));
    ++stats_.written;
}

}  // namespace ranged
