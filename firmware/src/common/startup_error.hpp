// The one way a part refuses to start: every builder of the session (source, calibration folder, sinks)
// throws this with a message naming the key, file or device; run_daemon catches it once and exits 2.
#pragma once

#include <stdexcept>
#include <string>

namespace ranged {

class StartupError : public std::runtime_error {
public:
    explicit StartupError(const std::string& message) : std::runtime_error(message) {}
};

}  // namespace ranged
