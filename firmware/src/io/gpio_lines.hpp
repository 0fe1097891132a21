// GPIO lines as the zone outputs use them; one backend per file (libgpiod v1, libgpiod v2, simulated).
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "config/config.hpp"

namespace ranged {

class GpioLines {
public:
    virtual ~GpioLines() = default;
    // Requests the lines with the consumer name "ranged": outputs start de-energized. False and a message
    // naming the chip and line (and who holds it) when a line cannot be had.
    virtual bool request(const std::vector<unsigned>& outputs, const std::vector<unsigned>& inputs,
                         bool active_low, std::string& error) = 0;
    virtual bool set(unsigned line, bool energized) = 0;
    virtual std::optional<bool> get(unsigned line) = 0;
    virtual void release() = 0;
    // The frame the next changes follow from (the simulated chip logs it with each change, to measure
    // frame-arrival-to-output latency); hardware backends ignore it.
    virtual void note_frame(int64_t /*frame*/, int64_t /*arrival_ns*/) {}
    virtual std::string describe() const = 0;
};

// "sim:FILE" gives the simulated chip; anything else the libgpiod backend this build has.
std::unique_ptr<GpioLines> make_gpio_lines(const std::string& chip, std::string& error);

// The simulated chip: records every output change, with CLOCK_MONOTONIC time and frame, to a JSON-lines file;
// inputs read from FILE.inputs ("line value" per line) so tests can press a button.
std::unique_ptr<GpioLines> make_simulated_gpio(const std::string& path);
std::unique_ptr<GpioLines> make_libgpiod_lines(const std::string& chip, std::string& error);

}  // namespace ranged
