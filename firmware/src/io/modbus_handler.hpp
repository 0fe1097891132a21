// Answers one complete Modbus request (TCP or RTU frame) from the register image of the latest frame.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <modbus/modbus.h>

#include "common/control.hpp"
#include "io/register_map.hpp"

namespace ranged {

enum class ModbusTransport { Tcp, Rtu };

struct ModbusStats {
    std::atomic<uint64_t> requests{0};
    std::atomic<uint64_t> exceptions{0};
    std::atomic<uint64_t> writes_accepted{0};
    std::atomic<uint64_t> dropped{0};  // malformed frames, bad CRC, refused clients
};

// Modbus CRC-16 (polynomial 0xA001, initial 0xFFFF), sent low byte first.
uint16_t modbus_crc16(const uint8_t* data, size_t length);

struct DeviceIdentity {
    std::string vendor = "ranged project";
    std::string product_code = "ranged";
    std::string revision = RANGED_VERSION;
    std::string vendor_url = "https://example.invalid/ranged";
    std::string product_name = "ranged camera proximity sensor";
    std::string model_name = "ranged mono";
};

class ModbusHandler {
public:
    ModbusHandler(ControlState& control, bool write_enable, size_t zone_count, size_t line_count,
                  DeviceIdentity identity = {});
    ~ModbusHandler();
    ModbusHandler(const ModbusHandler&) = delete;
    ModbusHandler& operator=(const ModbusHandler&) = delete;

    // Called once per frame by the processing thread; requests after this see the new image whole.
    void publish(std::shared_ptr<const RegisterImage> image);

    // Handles one complete frame: TCP = MBAP header + PDU; RTU = address + PDU + CRC (already checked).
    // Replies through `ctx` (whose socket is the client's). Returns false when the frame was dropped.
    // Never throws; any byte sequence is safe (the fuzzer holds it to that).
    bool handle(modbus_t* ctx, ModbusTransport transport, const uint8_t* frame, size_t length);

    const ModbusStats& stats() const { return stats_; }

private:
    bool handle_device_id(modbus_t* ctx, ModbusTransport t, const uint8_t* req, size_t offset, size_t pdu_len);
    int validate_write(const uint8_t* pdu, size_t pdu_len, bool apply);
    void send_raw(modbus_t* ctx, ModbusTransport t, const uint8_t* req, const std::vector<uint8_t>& pdu);

    ControlState& control_;
    const bool write_enable_;
    const size_t zone_count_, line_count_;
    DeviceIdentity identity_;
    std::mutex image_mutex_;
    std::shared_ptr<const RegisterImage> image_;
    std::mutex mapping_mutex_;  // TCP and RTU threads share one mapping, filled per request
    modbus_mapping_t* mapping_;
    ModbusStats stats_;
};

}  // namespace ranged
