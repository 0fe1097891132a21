// libgpiod 1.x (Debian bookworm: 1.6) backend. CMake compiles this file or gpio_libgpiod_v2.cpp, by version.
#include <gpiod.h>

#include <cerrno>
#include <cstring>
#include <map>

#include "io/gpio_lines.hpp"

namespace ranged {

namespace {

class LibgpiodV1 : public GpioLines {
public:
    explicit LibgpiodV1(gpiod_chip* chip, std::string name) : chip_(chip), name_(std::move(name)) {}
    ~LibgpiodV1() override {
        release();
        gpiod_chip_close(chip_);
    }
    bool request(const std::vector<unsigned>& outputs, const std::vector<unsigned>& inputs, bool active_low,
                 std::string& error) override {
        const int flags = active_low ? GPIOD_LINE_REQUEST_FLAG_ACTIVE_LOW : 0;
        auto take = [&](unsigned offset, bool output) {
            gpiod_line* line = gpiod_chip_get_line(chip_, offset);
            if (!line) {
                error = name_ + " line " + std::to_string(offset) + ": " + std::strerror(errno);
                return false;
            }
            // Outputs start de-energized (0): start-up is not "all well".
            const int rc = output ? gpiod_line_request_output_flags(line, "ranged", flags, 0)
                                  : gpiod_line_request_input_flags(line, "ranged", 0);
            if (rc != 0) {
                const int e = errno;
                gpiod_line_update(line);
                const char* holder = gpiod_line_consumer(line);
                error = name_ + ": cannot request line " + std::to_string(offset) + " (" + std::strerror(e) + ")" +
                        (holder ? "; line " + std::to_string(offset) + " is held by \"" + holder + "\"" : std::string());
                return false;
            }
            lines_[offset] = line;
            return true;
        };
        for (unsigned o : outputs)
            if (!take(o, true)) return false;
        for (unsigned i : inputs)
            if (!take(i, false)) return false;
        return true;
    }
    bool set(unsigned offset, bool energized) override {
        auto it = lines_.find(offset);
        return it != lines_.end() && gpiod_line_set_value(it->second, energized ? 1 : 0) == 0;
    }
    std::optional<bool> get(unsigned offset) override {
        auto it = lines_.find(offset);
        if (it == lines_.end()) return std::nullopt;
        const int v = gpiod_line_get_value(it->second);
        if (v < 0) return std::nullopt;
        return v != 0;
    }
    void release() override {
        for (auto& [o, l] : lines_) {
            if (gpiod_line_direction(l) == GPIOD_LINE_DIRECTION_OUTPUT) gpiod_line_set_value(l, 0);
            gpiod_line_release(l);
        }
        lines_.clear();
    }
    std::string describe() const override { return "libgpiod 1 chip " + name_; }

private:
    gpiod_chip* chip_;
    std::string name_;
    std::map<unsigned, gpiod_line*> lines_;
};

}  // namespace

std::unique_ptr<GpioLines> make_libgpiod_lines(const std::string& chip, std::string& error) {
    gpiod_chip* c = gpiod_chip_open_lookup(chip.c_str());
    if (!c) {
        error = "GPIO chip \"" + chip + "\": cannot open (" + std::strerror(errno) + ")";
        return nullptr;
    }
    return std::make_unique<LibgpiodV1>(c, chip);
}

}  // namespace ranged
