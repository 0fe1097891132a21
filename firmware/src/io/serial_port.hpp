// Opens a tty raw with the configured baud, parity and stop bits (termios).
#pragma once

#include <string>

#include "config/config.hpp"

namespace ranged {

// Returns the file descriptor, or -1 with the reason in `error`.
int open_serial_port(const SerialConfig& config, std::string& error);

}  // namespace ranged
