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
    std::string codes;
    for (const auto& f : fault_codes(r.faults)) codes += (codes.empty() ? "" : ",") + f;
    notify::status(fixed(fps, 1) + " fps, nearest " + (r.nearest_m ? fixed(*r.nearest_m, 3) + " m" : std::string("none")) +
                   ", faults " + (codes.empty() ? std::string("none") : codes));
    ++stats_.written;
}

}  // namespace ranged
