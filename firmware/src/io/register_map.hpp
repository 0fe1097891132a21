// The one definition of the Modbus register map: --print-register-map, docs/modbus.md, rangecfg registers
// and the servers all come from here.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "common/control.hpp"
#include "common/report.hpp"

namespace ranged {

enum class RegTable { Input, Holding, Coil, Discrete };

struct RegisterDef {
    RegTable table;
    int address;
    int words;  // 2: a 32-bit value, high word first
    std::string name;
    std::string unit;
    std::string meaning;
    bool writable = false;
    int min = 0, max = 0;  // limits of a writable holding register
};

constexpr int kRegisterMapVersion = 1;
constexpr int kMaxZones = 16;
constexpr int kMaxLines = 16;
constexpr int kNearestObjects = 8;

// Address blocks (see register_map() for every register).
constexpr int kInputCount = 138;        // input registers 0..137
constexpr int kExtStart = 80;           // the extensions in every table start here
constexpr int kHoldingCount = 2 * kMaxZones;  // 80..111
constexpr int kCoilCount = kMaxLines + 3;     // 80..98
constexpr int kDiscreteCount = 35;            // 80..114
constexpr int kCoilResetAll = kExtStart + kMaxLines;      // 96
constexpr int kCoilResetLatches = kExtStart + kMaxLines + 1;  // 97
constexpr int kCoilClearOverrides = kExtStart + kMaxLines + 2;  // 98
// The zone write rules of common/control.hpp, in the registers' millimetres.
constexpr int kZoneDistanceMinMm = static_cast<int>(kZoneSettingDistanceMinM * 1000 + 0.5);
constexpr int kZoneDistanceMaxMm = static_cast<int>(kZoneSettingDistanceMaxM * 1000 + 0.5);
constexpr int kZoneHysteresisMaxMm = static_cast<int>(kZoneSettingHysteresisMaxM * 1000 + 0.5);

std::vector<RegisterDef> register_map();
std::string register_map_json();
const char* table_name(RegTable t);

// The values of one frame, built once per frame and served whole: a request never mixes two frames.
struct RegisterImage {
    std::vector<uint16_t> input = std::vector<uint16_t>(kInputCount, 0);
    std::vector<uint8_t> discrete = std::vector<uint8_t>(kDiscreteCount, 0);
};

struct ImageContext {
    std::vector<std::string> class_names;  // object classes in config order
    uint32_t uptime_s = 0;
    uint32_t dropped_frames = 0;
    double fps = 0;
};

RegisterImage build_register_image(const Report& r, const ImageContext& ctx);

// Holding registers are the current zone settings (they change on a write, before the next frame).
std::vector<uint16_t> holding_registers(const std::vector<ZoneSetting>& zones);

}  // namespace ranged
