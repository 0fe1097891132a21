// GPIO sink. It runs on the processing thread, so an output follows its decision in the same frame.
#include "io/gpio_sink.hpp"

#include <stdexcept>

#include "common/clock.hpp"
#include "common/log.hpp"
#include "common/startup_error.hpp"

namespace ranged {

std::string GpioSink::key(const Config& config) {
    const GpioConfig& g = *config.gpio;
    auto line = [](const std::optional<int>& l) { return l ? std::to_string(*l) : std::string("-"); };
    std::string k = g.chip + "|" + (g.active_low ? "low" : "high") + "|zones";
    for (const auto& z : config.zones) k += " " + line(z.gpio_line);
    return k + "|fault " + line(g.fault_line) + "|heartbeat " + line(g.heartbeat_line) + "|reset " + line(g.reset_line) +
           "|count_reset " + line(g.count_reset_line);
}

GpioSink::GpioSink(const Config& config, ControlState& control, std::unique_ptr<GpioLines> adopted)
    : config_(*config.gpio), control_(control), key_(key(config)) {
    std::vector<unsigned> outs, ins;
    for (const auto& z : config.zones) {
        zone_lines_.push_back(z.gpio_line);
        if (z.gpio_line) outs.push_back(static_cast<unsigned>(*z.gpio_line));
    }
    if (config_.fault_line) outs.push_back(static_cast<unsigned>(*config_.fault_line));
    if (config_.heartbeat_line) outs.push_back(static_cast<unsigned>(*config_.heartbeat_line));
    if (config_.reset_line) inputs_.push_back({*config_.reset_line});
    if (config_.count_reset_line) inputs_.push_back({*config_.count_reset_line});
    for (const auto& i : inputs_) ins.push_back(static_cast<unsigned>(i.line));
    if (adopted) {  // a reload: the same lines, already requested, left as they are
        lines_ = std::move(adopted);
        return;
    }
    std::string error;
    lines_ = make_gpio_lines(config_.chip, error);
    if (!lines_) throw StartupError(error);
    if (!lines_->request(outs, ins, config_.active_low, error)) throw StartupError(error);
}

GpioSink::~GpioSink() { finish(); }

std::string GpioSink::describe() const { return lines_->describe(); }

void GpioSink::apply(const Report& r, bool frame) {
    bool ok = true;
    for (size_t k = 0; k < zone_lines_.size() && k < r.zones.size(); ++k)
        if (zone_lines_[k]) ok = lines_->set(static_cast<unsigned>(*zone_lines_[k]), frame && r.zones[k].output_on) && ok;
    // The fault output is energized while there is no fault and frames arrive.
    if (config_.fault_line) ok = lines_->set(static_cast<unsigned>(*config_.fault_line), frame && r.faults == 0) && ok;
    if (config_.heartbeat_line && frame) {
        // Toggles per processed frame: an external watchdog relay drops out when it stops (hang, crash, SIGKILL).
        heartbeat_ = !heartbeat_;
        ok = lines_->set(static_cast<unsigned>(*config_.heartbeat_line), heartbeat_) && ok;
    }
    if (!ok && !stats_.failed) log::error("GPIO: setting an output failed (" + lines_->describe() + ")");
    stats_.failed = stats_.failed || !ok;
    ++stats_.written;
}

void GpioSink::poll_inputs() {
    const int64_t now = monotonic_ns();
    for (size_t i = 0; i < inputs_.size(); ++i) {
        auto& in = inputs_[i];
        const bool v = lines_->get(static_cast<unsigned>(in.line)).value_or(false);
        if (v != in.candidate) {
            in.candidate = v;
            in.since_ns = now;
        }
        if (in.candidate != in.stable && now - in.since_ns >= static_cast<int64_t>(config_.debounce_ms) * 1000000) {
            in.stable = in.candidate;
            if (in.stable) {  // a press (rising edge after debounce)
                if (config_.reset_line && in.line == *config_.reset_line) {
                    control_.request_latch_reset();
                    log::info("GPIO reset input: latched zones released");
                } else {
                    control_.request_count_reset(-1);
                    log::info("GPIO count-reset input: every line's counts reset");
                }
            }
        }
    }
}

void GpioSink::publish(const Report& r) {
    lines_->note_frame(r.frame, r.arrival_ns);
    apply(r, true);
    poll_inputs();
}

void GpioSink::publish_idle(const Report& r) {
    apply(r, false);
    poll_inputs();
}

std::unique_ptr<GpioLines> GpioSink::hand_over() {
    finished_ = true;
    return std::move(lines_);
}

void GpioSink::finish() {
    if (finished_) return;
    finished_ = true;
    // Exit de-energizes everything, before the lines are given back.
    lines_->release();
}

}  // namespace ranged
