// Request handling. Every frame is checked for its exact length before libmodbus's modbus_reply reads it:
// we frame requests ourselves (libmodbus 3.1.6 cannot frame function 43), so modbus_reply must never be
// handed a frame shorter than its function implies.
#include "io/modbus_handler.hpp"

#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>

namespace ranged {

namespace {

uint16_t be16(const uint8_t* p) { return static_cast<uint16_t>((p[0] << 8) | p[1]); }

// Expected PDU length of a request from its first bytes; 0 when the function is not one we know the
// shape of (libmodbus then answers ILLEGAL FUNCTION), -1 when too short to tell.
long expected_pdu_length(const uint8_t* pdu, size_t len) {
    switch (pdu[0]) {
        case 0x01: case 0x02: case 0x03: case 0x04: case 0x05: case 0x06: return 5;
        case 0x0F: case 0x10: return len < 6 ? -1 : 6 + pdu[5];
        case 0x11: return 1;
        case 0x16: return 7;
        case 0x17: return len < 10 ? -1 : 10 + pdu[9];
        case 0x2B: return 4;
        default: return 0;
    }
}

}  // namespace

uint16_t modbus_crc16(const uint8_t* data, size_t length) {
    uint16_t crc = 0xFFFF;
    for (size_t i = 0; i < length; ++i) {
        crc ^= data[i];
        for (int b = 0; b < 8; ++b) crc = (crc & 1) ? static_cast<uint16_t>((crc >> 1) ^ 0xA001) : static_cast<uint16_t>(crc >> 1);
    }
    return crc;
}

ModbusHandler::ModbusHandler(ControlState& control, bool write_enable, size_t zone_count, size_t line_count,
                             DeviceIdentity identity)
    : control_(control),
      write_enable_(write_enable),
      zone_count_(zone_count),
      line_count_(line_count),
      identity_(std::move(identity)),
      image_(std::make_shared<RegisterImage>()),
      mapping_(modbus_mapping_new_start_address(kExtStart, kCoilCount, kExtStart, kDiscreteCount, kExtStart,
                                                kHoldingCount, 0, kInputCount)) {}

ModbusHandler::~ModbusHandler() { modbus_mapping_free(mapping_); }

void ModbusHandler::publish(std::shared_ptr<const RegisterImage> image) {
    std::lock_guard<std::mutex> lock(image_mutex_);
    image_ = std::move(image);
}

// Checks (and with `apply`, performs) a write. Returns 0 when acceptable, else a Modbus exception code.
int ModbusHandler::validate_write(const uint8_t* pdu, size_t pdu_len, bool apply) {
    const uint8_t fn = pdu[0];
    const int addr = be16(pdu + 1);
    auto coil = [&](int a, bool on) -> int {
        if (a < kExtStart || a >= kExtStart + kCoilCount) return MODBUS_EXCEPTION_ILLEGAL_DATA_ADDRESS;
        const int line = a - kExtStart;
        if (line < kMaxLines && static_cast<size_t>(line) >= line_count_) return MODBUS_EXCEPTION_ILLEGAL_DATA_ADDRESS;
        if (apply && on) {
            if (a == kCoilResetLatches) control_.request_latch_reset();
            else if (a == kCoilClearOverrides) control_.request_clear_overrides("modbus");
            else control_.request_count_reset(a == kCoilResetAll ? -1 : line);
        }
        return 0;
    };
    auto holding = [&](int a, uint16_t v, std::vector<std::pair<int, uint16_t>>& out) -> int {
        if (a < kExtStart || a >= kExtStart + kHoldingCount) return MODBUS_EXCEPTION_ILLEGAL_DATA_ADDRESS;
        const size_t zone = static_cast<size_t>(a - kExtStart) / 2;
        if (zone >= zone_count_) return MODBUS_EXCEPTION_ILLEGAL_DATA_ADDRESS;
        const bool is_distance = (a - kExtStart) % 2 == 0;
        const int lo = is_distance ? kZoneDistanceMinMm : 0;
        const int hi = is_distance ? kZoneDistanceMaxMm : kZoneHysteresisMaxMm;
        if (v < lo || v > hi) return MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE;
        out.emplace_back(a, v);
        return 0;
    };
    std::vector<std::pair<int, uint16_t>> regs;
    if (fn == 0x05) {
        const uint16_t v = be16(pdu + 3);
        if (v != 0xFF00 && v != 0x0000) return MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE;
        return coil(addr, v == 0xFF00);
    }
    if (fn == 0x0F) {
        const int qty = be16(pdu + 3);
        if (qty < 1 || qty > 0x7B0 || pdu[5] != (qty + 7) / 8 || pdu_len != static_cast<size_t>(6 + pdu[5]))
            return MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE;
        for (int i = 0; i < qty; ++i) {
            const bool on = (pdu[6 + i / 8] >> (i % 8)) & 1;
            if (int e = coil(addr + i, false)) return e;  // check every address before acting on any
            (void)on;
        }
        if (apply)
            for (int i = 0; i < qty; ++i) coil(addr + i, (pdu[6 + i / 8] >> (i % 8)) & 1);
        return 0;
    }
    if (fn == 0x06) {
        if (int e = holding(addr, be16(pdu + 3), regs)) return e;
    } else if (fn == 0x10) {
        const int qty = be16(pdu + 3);
        if (qty < 1 || qty > 123 || pdu[5] != qty * 2 || pdu_len != static_cast<size_t>(6 + pdu[5]))
            return MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE;
        for (int i = 0; i < qty; ++i)
            if (int e = holding(addr + i, be16(pdu + 6 + 2 * i), regs)) return e;  // all or nothing
    }
    if (apply) {
        for (const auto& [a, v] : regs) {
            const size_t zone = static_cast<size_t>(a - kExtStart) / 2;
            if ((a - kExtStart) % 2 == 0) control_.set_zone(zone, v / 1000.0, std::nullopt);
            else control_.set_zone(zone, std::nullopt, v / 1000.0);
        }
    }
    return 0;
}

void ModbusHandler::send_raw(modbus_t* ctx, ModbusTransport t, const uint8_t* req, const std::vector<uint8_t>& pdu) {
    std::vector<uint8_t> adu;
    if (t == ModbusTransport::Tcp) {
        const size_t len = pdu.size() + 1;
        adu = {req[0], req[1], 0, 0, static_cast<uint8_t>(len >> 8), static_cast<uint8_t>(len & 0xff), req[6]};
        adu.insert(adu.end(), pdu.begin(), pdu.end());
    } else {
        adu.push_back(req[0]);
        adu.insert(adu.end(), pdu.begin(), pdu.end());
        const uint16_t crc = modbus_crc16(adu.data(), adu.size());
        adu.push_back(static_cast<uint8_t>(crc & 0xff));
        adu.push_back(static_cast<uint8_t>(crc >> 8));
    }
    const int fd = modbus_get_socket(ctx);
    size_t off = 0;
    while (off < adu.size()) {
        const ssize_t n = t == ModbusTransport::Tcp ? ::send(fd, adu.data() + off, adu.size() - off, MSG_NOSIGNAL)
                                                    : ::write(fd, adu.data() + off, adu.size() - off);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) return;
        off += static_cast<size_t>(n);
    }
}

bool ModbusHandler::handle_device_id(modbus_t* ctx, ModbusTransport t, const uint8_t* req, size_t o, size_t pdu_len) {
    (void)pdu_len;
    const uint8_t mei = req[o + 1], code = req[o + 2];
    uint8_t object = req[o + 3];
    if (mei != 0x0E) {  // only Read Device Identification of the MEI transports
        ++stats_.exceptions;
        modbus_reply_exception(ctx, req, MODBUS_EXCEPTION_ILLEGAL_FUNCTION);
        return true;
    }
    const std::vector<std::string> objects = {identity_.vendor,     identity_.product_code, identity_.revision,
                                              identity_.vendor_url, identity_.product_name, identity_.model_name};
    if (code < 1 || code > 4) {
        ++stats_.exceptions;
        modbus_reply_exception(ctx, req, MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE);
        return true;
    }
    std::vector<uint8_t> ids;
    if (code == 4) {
        if (object >= objects.size()) {
            ++stats_.exceptions;
            modbus_reply_exception(ctx, req, MODBUS_EXCEPTION_ILLEGAL_DATA_ADDRESS);
            return true;
        }
        ids.push_back(object);
    } else {
        const uint8_t last = code == 1 ? 2 : static_cast<uint8_t>(objects.size() - 1);
        if (object > last) object = 0;  // the standard: an unknown first object restarts at 0
        for (uint8_t i = object; i <= last; ++i) ids.push_back(i);
    }
    // Conformity 0x82: regular identification, stream and individual access. Everything fits one response.
    std::vector<uint8_t> pdu = {0x2B, 0x0E, code, 0x82, 0x00, 0x00, static_cast<uint8_t>(ids.size())};
    for (uint8_t id : ids) {
        const std::string& s = objects[id];
        pdu.push_back(id);
        pdu.push_back(static_cast<uint8_t>(s.size()));
        pdu.insert(pdu.end(), s.begin(), s.end());
    }
    send_raw(ctx, t, req, pdu);
    return true;
}

bool ModbusHandler::handle(modbus_t* ctx, ModbusTransport t, const uint8_t* frame, size_t length) {
    const size_t offset = t == ModbusTransport::Tcp ? 7 : 1;
    const size_t tail = t == ModbusTransport::Tcp ? 0 : 2;  // RTU CRC
    if (length < offset + 1 + tail || length > MODBUS_MAX_ADU_LENGTH) {
        ++stats_.dropped;
        return false;
    }
    // A zero-padded copy: libmodbus may read up to the maximum ADU length of the function's layout.
    uint8_t req[MODBUS_MAX_ADU_LENGTH + 8] = {};
    std::memcpy(req, frame, length);
    const uint8_t* pdu = req + offset;
    const size_t pdu_len = length - offset - tail;
    ++stats_.requests;
    const bool broadcast = t == ModbusTransport::Rtu && req[0] == 0;

    const long expected = expected_pdu_length(pdu, pdu_len);
    if (expected != 0 && (expected < 0 || static_cast<size_t>(expected) != pdu_len)) {
        ++stats_.exceptions;
        if (!broadcast) modbus_reply_exception(ctx, req, MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE);
        return true;
    }
    const uint8_t fn = pdu[0];
    if (fn == 0x2B) return broadcast ? true : handle_device_id(ctx, t, req, offset, pdu_len);
    // Only what modbus_reply implements is handed to it: libmodbus 3.1.6 silently drops some codes
    // (07 read exception status answers nothing), and a PLC must get exception 01 for those instead.
    const bool offered = (fn >= 0x01 && fn <= 0x06) || fn == 0x0F || fn == 0x10 || fn == 0x11 || fn == 0x16 || fn == 0x17;
    if (!offered) {
        ++stats_.exceptions;
        if (!broadcast) modbus_reply_exception(ctx, req, MODBUS_EXCEPTION_ILLEGAL_FUNCTION);
        return true;
    }
    const bool is_write = fn == 0x05 || fn == 0x06 || fn == 0x0F || fn == 0x10 || fn == 0x16 || fn == 0x17;
    if (is_write) {
        // Mask write and write-read are not offered: every write goes through the limit checks below.
        int e = (!write_enable_ || fn == 0x16 || fn == 0x17) ? MODBUS_EXCEPTION_ILLEGAL_FUNCTION
                                                             : validate_write(pdu, pdu_len, false);
        if (e) {
            ++stats_.exceptions;
            if (!broadcast) modbus_reply_exception(ctx, req, e);
            return true;
        }
        validate_write(pdu, pdu_len, true);
        ++stats_.writes_accepted;
    }
    if (!is_write && fn <= 0x04) {
        // Checked here, not left to modbus_reply: on these exceptions libmodbus 3.1.6 sleeps its response
        // timeout and flushes the socket first (response_exception's to_flush), stalling this server thread.
        const int addr = be16(pdu + 1), qty = be16(pdu + 3);
        const int max_qty = fn <= 0x02 ? MODBUS_MAX_READ_BITS : MODBUS_MAX_READ_REGISTERS;
        int start = kExtStart, count = 0;
        switch (fn) {
            case 0x01: count = kCoilCount; break;
            case 0x02: count = kDiscreteCount; break;
            case 0x03: count = kHoldingCount; break;
            default: start = 0, count = kInputCount; break;
        }
        int e = 0;
        if (qty < 1 || qty > max_qty) e = MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE;
        else if (addr < start || addr + qty > start + count) e = MODBUS_EXCEPTION_ILLEGAL_DATA_ADDRESS;
        if (e) {
            ++stats_.exceptions;
            if (!broadcast) modbus_reply_exception(ctx, req, e);
            return true;
        }
    }
    if (broadcast) return true;  // broadcasts are never answered
    std::shared_ptr<const RegisterImage> img;
    {
        std::lock_guard<std::mutex> lock(image_mutex_);
        img = image_;
    }
    const auto holding = holding_registers(control_.zones());
    std::lock_guard<std::mutex> lock(mapping_mutex_);
    std::copy(img->input.begin(), img->input.end(), mapping_->tab_input_registers);
    std::copy(holding.begin(), holding.end(), mapping_->tab_registers);
    std::copy(img->discrete.begin(), img->discrete.end(), mapping_->tab_input_bits);
    std::fill(mapping_->tab_bits, mapping_->tab_bits + kCoilCount, 0);  // reset coils always read 0
    if (modbus_reply(ctx, req, static_cast<int>(length), mapping_) < 0) {
        ++stats_.dropped;
        return false;
    }
    return true;
}

}  // namespace ranged
