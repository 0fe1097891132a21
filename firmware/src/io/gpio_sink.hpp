// GPIO outputs: one line per zone, a fault line, a heartbeat; reset inputs with debounce. Energized = all well.
#pragma once

#include <memory>
#include <string>

#include "common/control.hpp"
#include "config/config.hpp"
#include "io/gpio_lines.hpp"
#include "io/sink.hpp"

namespace ranged {

class GpioSink : public Sink {
public:
    // Requests every line at start (de-energized); throws StartupError with the reason when it cannot.
    // `adopted`: lines a previous session requested for the same key (a reload), used as they are.
    GpioSink(const Config& config, ControlState& control, std::unique_ptr<GpioLines> adopted = nullptr);
    // The chip, the output and input lines and their polarity: equal keys drive the same lines the same way.
    static std::string key(const Config& config);
    std::string key() const { return key_; }
    // Gives the lines up as they are, not released (a reload); the sink is finished after it.
    std::unique_ptr<GpioLines> hand_over();
    ~GpioSink() override;
    std::string name() const override { return "gpio"; }
    void publish(const Report& report) override;
    void publish_idle(const Report& report) override;
    void finish() override;
    SinkStats stats() const override { return stats_; }
    std::string describe() const;

private:
    void apply(const Report& r, bool frame);
    void poll_inputs();

    GpioConfig config_;
    std::vector<std::optional<int>> zone_lines_;
    ControlState& control_;
    std::unique_ptr<GpioLines> lines_;
    bool heartbeat_ = false;
    struct Input {
        int line;
        bool stable = false, candidate = false;
        int64_t since_ns = 0;
    };
    std::vector<Input> inputs_;
    SinkStats stats_;
    bool finished_ = false;
    std::string key_;
};

}  // namespace ranged
