// The clocks every part shares: CLOCK_MONOTONIC nanoseconds (frame arrival, output latency) and
// millisecond intervals on std::chrono::steady_clock (which is CLOCK_MONOTONIC on Linux).
#pragma once

#include <chrono>
#include <cstdint>

namespace ranged {

using Clock = std::chrono::steady_clock;

inline int64_t monotonic_ns() {
    return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch()).count();
}

inline double ms_between(Clock::time_point a, Clock::time_point b) {
    return std::chrono::duration<double, std::milli>(b - a).count();
}

}  // namespace ranged
