// The simulated GPIO chip (tests and benchmarks): no hardware; every change is a JSON line with its time.
#include <fstream>
#include <map>

#include <nlohmann/json.hpp>

#include "common/clock.hpp"
#include "io/gpio_lines.hpp"

namespace ranged {

namespace {
class SimulatedGpio : public GpioLines {
public:
    explicit SimulatedGpio(std::string path) : path_(std::move(path)) {}
    bool request(const std::vector<unsigned>& outputs, const std::vector<unsigned>& inputs, bool active_low,
                 std::string& error) override {
        out_.open(path_, std::ios::out | std::ios::trunc);
        if (!out_) {
            error = "sim:" + path_ + ": cannot write the simulated chip's log";
            return false;
        }
        active_low_ = active_low;
        for (unsigned l : outputs) {
            state_[l] = false;
            log(l, false, "request");
        }
        inputs_ = inputs;
        return true;
    }
    bool set(unsigned line, bool energized) override {
        auto it = state_.find(line);
        if (it == state_.end()) return false;
        if (it->second == energized) return true;
        it->second = energized;
        log(line, energized, "set");
        return true;
    }
    std::optional<bool> get(unsigned line) override {
        std::ifstream in(path_ + ".inputs");
        unsigned l = 0;
        int v = 0;
        while (in >> l >> v)
            if (l == line) return v != 0;
        return false;
    }
    void release() override {
        for (auto& [l, on] : state_) {
            if (on) log(l, false, "release");
            on = false;
        }
        if (out_.is_open()) out_.close();
    }
    std::string describe() const override { return "simulated GPIO chip (log " + path_ + ")"; }
    void note_frame(int64_t frame, int64_t arrival_ns) override {
        frame_ = frame;
        arrival_ns_ = arrival_ns;
    }

private:
    void log(unsigned line, bool energized, const char* why) {
        const int64_t frame = frame_, arrival = arrival_ns_;
        const int64_t now = monotonic_ns();
        nlohmann::ordered_json j{{"t_ns", now}, {"line", line}, {"energized", energized},
                                 // the electrical level, after active_low
                                 {"level", energized != active_low_ ? 1 : 0}, {"why", why}, {"frame", frame}};
        if (arrival > 0) j["since_arrival_ms"] = static_cast<double>(now - arrival) / 1e6;
        out_ << j.dump() << "\n";
        out_.flush();
    }

    std::string path_;
    std::ofstream out_;
    std::map<unsigned, bool> state_;
    std::vector<unsigned> inputs_;
    bool active_low_ = false;
    int64_t frame_ = -1, arrival_ns_ = 0;  // the frame the outputs last followed
};
}  // namespace

std::unique_ptr<GpioLines> make_simulated_gpio(const std::string& path) { return std::make_unique<SimulatedGpio>(path); }

std::unique_ptr<GpioLines> make_gpio_lines(const std::string& chip, std::string& error) {
    if (chip.rfind("sim:", 0) == 0) return make_simulated_gpio(chip.substr(4));
    return make_libgpiod_lines(chip, error);
}

}  // namespace ranged
