// sd_notify through libsystemd.
#include "app/notify.hpp"

#include <chrono>
#include <cstdint>

#include <systemd/sd-daemon.h>

namespace ranged::notify {

namespace {
using Clock = std::chrono::steady_clock;
Clock::time_point g_last_ping{};
uint64_t g_period_us = 0;
bool g_checked = false;
}  // namespace

void ready() { sd_notify(0, "READY=1"); }
void stopping() { sd_notify(0, "STOPPING=1"); }
void reloading() { sd_notify(0, "RELOADING=1"); }

void loop_alive() {
    if (!g_checked) {
        g_checked = true;
        uint64_t usec = 0;
        if (sd_watchdog_enabled(0, &usec) > 0) g_period_us = usec;
    }
    if (g_period_us == 0) return;
    const auto now = Clock::now();
    if (now - g_last_ping >= std::chrono::microseconds(g_period_us / 4)) {
        sd_notify(0, "WATCHDOG=1");
        g_last_ping = now;
    }
}

void status(const std::string& text) { sd_notify(0, ("STATUS=" + text).c_str()); }

}  // namespace ranged::notify
