// libgpiod 2.x (Debian trixie: 2.2) backend. CMake compiles this file or gpio_libgpiod_v1.cpp, by version.
#include <gpiod.h>

#include <cerrno>
#include <cstring>
#include <map>

#include "io/gpio_lines.hpp"

namespace ranged {

namespace {

class LibgpiodV2 : public GpioLines {
public:
    LibgpiodV2(gpiod_chip* chip, std::string name) : chip_(chip), name_(std::move(name)) {}
    ~LibgpiodV2() override {
        release();
        gpiod_chip_close(chip_);
    }
    bool request(const std::vector<unsigned>& outputs, const std::vector<unsigned>& inputs, bool active_low,
                 std::string& error) override {
        gpiod_line_settings* out = gpiod_line_settings_new();
        gpiod_line_settings* in = gpiod_line_settings_new();
        gpiod_line_config* lc = gpiod_line_config_new();
        gpiod_request_config* rc = gpiod_request_config_new();
        bool ok = out && in && lc && rc;
        if (ok) {
            gpiod_line_settings_set_direction(out, GPIOD_LINE_DIRECTION_OUTPUT);
            // Outputs start de-energized: start-up is not "all well".
            gpiod_line_settings_set_output_value(out, GPIOD_LINE_VALUE_INACTIVE);
            gpiod_line_settings_set_active_low(out, active_low);
            gpiod_line_settings_set_direction(in, GPIOD_LINE_DIRECTION_INPUT);
            gpiod_request_config_set_consumer(rc, "ranged");
            std::vector<unsigned> o(outputs.begin(), outputs.end()), i(inputs.begin(), inputs.end());
            if (!o.empty()) ok = gpiod_line_config_add_line_settings(lc, o.data(), o.size(), out) == 0;
            if (ok && !i.empty()) ok = gpiod_line_config_add_line_settings(lc, i.data(), i.size(), in) == 0;
            if (ok && (!o.empty() || !i.empty())) {
                request_ = gpiod_chip_request_lines(chip_, rc, lc);
                ok = request_ != nullptr;
            }
        }
        if (!ok) {
            const int e = errno;
            error = name_ + ": cannot request lines (" + std::strerror(e) + ")";
            for (unsigned l : outputs) {
                if (gpiod_line_info* info = gpiod_chip_get_line_info(chip_, l)) {
                    if (gpiod_line_info_is_used(info)) {
                        const char* who = gpiod_line_info_get_consumer(info);
                        error += "; line " + std::to_string(l) + " is held by \"" + (who ? who : "?") + "\"";
                    }
                    gpiod_line_info_free(info);
                }
            }
        }
        outputs_ = outputs;
        if (rc) gpiod_request_config_free(rc);
        if (lc) gpiod_line_config_free(lc);
        if (in) gpiod_line_settings_free(in);
        if (out) gpiod_line_settings_free(out);
        return ok;
    }
    bool set(unsigned line, bool energized) override {
        return request_ && gpiod_line_request_set_value(request_, line, energized ? GPIOD_LINE_VALUE_ACTIVE
                                                                                  : GPIOD_LINE_VALUE_INACTIVE) == 0;
    }
    std::optional<bool> get(unsigned line) override {
        if (!request_) return std::nullopt;
        const gpiod_line_value v = gpiod_line_request_get_value(request_, line);
        if (v == GPIOD_LINE_VALUE_ERROR) return std::nullopt;
        return v == GPIOD_LINE_VALUE_ACTIVE;
    }
    void release() override {
        if (!request_) return;
        for (unsigned l : outputs_) gpiod_line_request_set_value(request_, l, GPIOD_LINE_VALUE_INACTIVE);
        gpiod_line_request_release(request_);
        request_ = nullptr;
    }
    std::string describe() const override { return "libgpiod 2 chip " + name_; }

private:
    gpiod_chip* chip_;
    std::string name_;
    gpiod_line_request* request_ = nullptr;
    std::vector<unsigned> outputs_;
};

}  // namespace

std::unique_ptr<GpioLines> make_libgpiod_lines(const std::string& chip, std::string& error) {
    // v2 opens chips by path only: accept a bare name as bookworm's lookup did.
    const std::string path = chip.rfind('/', 0) == 0 ? chip : "/dev/" + chip;
    gpiod_chip* c = gpiod_chip_open(path.c_str());
    if (!c) {
        error = "GPIO chip \"" + chip + "\": cannot open " + path + " (" + std::strerror(errno) + ")";
        return nullptr;
    }
    return std::make_unique<LibgpiodV2>(c, chip);
}

}  // namespace ranged
