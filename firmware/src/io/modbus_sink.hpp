// Modbus TCP and RTU servers, each on its own thread, serving the register image of the latest frame.
#pragma once

#include <atomic>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "common/control.hpp"
#include "config/config.hpp"
#include "io/modbus_handler.hpp"
#include "io/sink.hpp"

namespace ranged {

class ModbusSink : public Sink {
public:
    // Binds and opens at start-up; throws StartupError naming the address or device when it cannot.
    ModbusSink(const ModbusConfig& config, ControlState& control, std::vector<std::string> class_names,
               size_t zone_count, size_t line_count);
    ~ModbusSink() override;
    std::string name() const override { return "modbus"; }
    void publish(const Report& report) override;
    void publish_idle(const Report& report) override { publish(report); }
    void finish() override;
    SinkStats stats() const override;

    const ModbusStats& modbus_stats() const { return handler_.stats(); }
    std::string describe() const;

private:
    void serve_tcp();
    void serve_rtu();

    ModbusConfig config_;
    ModbusHandler handler_;
    ImageContext image_ctx_;
    std::atomic<bool> stop_{false};
    modbus_t* tcp_ctx_ = nullptr;
    std::vector<int> listen_fds_;  // every address the configured host resolves to
    std::vector<std::string> bound_;
    std::atomic<uint64_t> dropped_clients_{0};  // deadline, stalled, garbage, displaced
    modbus_t* rtu_ctx_ = nullptr;
    bool rs485_ = false;
    std::thread tcp_thread_, rtu_thread_;
    uint64_t published_ = 0;
    int64_t start_ns_ = 0;
    int64_t last_ns_ = 0;
    uint64_t last_frames_ = 0;
    double fps_ = 0;
};

}  // namespace ranged
