// systemd service notifications (sd_notify): READY, WATCHDOG from the frame loop, STATUS, STOPPING.
#pragma once

#include <string>

namespace ranged::notify {

// No-ops when not started by systemd (no NOTIFY_SOCKET).
void ready();
void stopping();
// A reload has begun; the next READY=1 ends it (systemd shows the unit as reloading meanwhile).
void reloading();
// Called on every pass of the frame loop (frames or idle ticks): pings the watchdog at a quarter of its
// period, so a lost camera (a fault the outputs report) never gets the daemon killed, but a hang does.
void loop_alive();
void status(const std::string& text);

}  // namespace ranged::notify
