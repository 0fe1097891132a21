// Register map (docs/modbus.md, generated from this file): the core registers, and the extensions from address 80 in every table.
#include "io/register_map.hpp"

#include <algorithm>
#include <cmath>

#include <nlohmann/json.hpp>

#include "common/faults.hpp"

namespace ranged {

namespace {
uint16_t mm(const std::optional<double>& m) {
    if (!m) return 65535;
    return static_cast<uint16_t>(std::clamp(std::lround(*m * 1000.0), 0L, 65534L));
}
void put32(std::vector<uint16_t>& r, int at, uint64_t v) {
    const auto x = static_cast<uint32_t>(std::min<uint64_t>(v, 0xffffffffu));
    r[static_cast<size_t>(at)] = static_cast<uint16_t>(x >> 16);
    r[static_cast<size_t>(at) + 1] = static_cast<uint16_t>(x & 0xffff);
}
}  // namespace

const char* table_name(RegTable t) {
    switch (t) {
        case RegTable::Input: return "input";
        case RegTable::Holding: return "holding";
        case RegTable::Coil: return "coil";
        case RegTable::Discrete: return "discrete";
    }
    return "?";
}

std::vector<RegisterDef> register_map() {
    using T = RegTable;
    std::vector<RegisterDef> m = {
        {T::Input, 0, 1, "map_version", "", "register map version (1)"},
        {T::Input, 1, 1, "status", "bits",
         "bit 0 healthy, 1 object present, 2 a warn zone alarms, 3 a stop zone alarms, 4 fault, 5 calibration loaded"},
        {T::Input, 2, 1, "heartbeat", "", "+1 per processed frame, wraps at 65535"},
        {T::Input, 3, 1, "nearest_mm", "mm", "nearest distance (65535 = nothing measured)"},
        {T::Input, 4, 2, "frames_processed", "", "frames processed (32 bits, high word first)"},
        {T::Input, 6, 1, "objects", "", "objects measured in this frame"},
        {T::Input, 7, 1, "fault_bits", "bits", "fault bits, one per code of the fault table (docs/faults.md)"},
        {T::Input, 8, 2, "events_total", "", "line crossings counted since start (32 bits): a change says a new one"},
        {T::Input, 10, 1, "last_event_line", "", "the last crossing: its line index (65535 = none yet)"},
        {T::Input, 11, 1, "last_event_dir", "", "its direction: 1 in, 2 out (0 = none yet)"},
        {T::Input, 12, 1, "last_event_track", "", "its track id (low 16 bits)"},
        {T::Input, 13, 2, "last_event_frame", "", "the frame on which it crossed (32 bits)"},
    };
    for (int k = 0; k < kMaxLines; ++k) {
        const std::string n = std::to_string(k);
        m.push_back({T::Input, 16 + 4 * k, 2, "line" + n + "_in", "", "line " + n + " (config order): count in"});
        m.push_back({T::Input, 18 + 4 * k, 2, "line" + n + "_out", "", "line " + n + ": count out"});
    }
    for (int k = 0; k < kNearestObjects; ++k) {
        const std::string n = std::to_string(k);
        const int a = kExtStart + 4 * k;
        m.push_back({T::Input, a, 1, "object" + n + "_distance_mm", "mm",
                     "the " + n + "-th nearest object: distance (65535 = none or not ranged)"});
        m.push_back({T::Input, a + 1, 1, "object" + n + "_class", "", "its class index in config order (65535 = none)"});
        m.push_back({T::Input, a + 2, 1, "object" + n + "_id", "", "its track id (low 16 bits)"});
        m.push_back({T::Input, a + 3, 1, "object" + n + "_flags", "bits", "bit 0 present, bit 1 cut off by the border"});
    }
    for (int k = 0; k < kMaxZones; ++k) {
        m.push_back({T::Input, 112 + k, 1, "zone" + std::to_string(k) + "_distance_mm", "mm",
                     "what zone " + std::to_string(k) + " sees (65535 = nothing)"});
    }
    m.push_back({T::Input, 128, 1, "zone_alarm_bits", "bits", "bit k: zone k alarms (as the serial line's zone_bits)"});
    m.push_back({T::Input, 129, 1, "zone_output_bits", "bits", "bit k: zone k's output is energized (all well)"});
    m.push_back({T::Input, 130, 1, "zone_count", "", "zones configured"});
    m.push_back({T::Input, 131, 1, "line_count", "", "counting lines configured"});
    m.push_back({T::Input, 132, 1, "fps_x100", "1/100 fps", "frames processed per second, x100"});
    m.push_back({T::Input, 133, 1, "latency_x100_ms", "1/100 ms", "frame arrival to record, x100 (65535 = over)"});
    m.push_back({T::Input, 134, 2, "uptime_s", "s", "seconds since start (32 bits)"});
    m.push_back({T::Input, 136, 2, "dropped_frames", "", "frames dropped by the newest-frame policy (32 bits)"});
    for (int k = 0; k < kMaxZones; ++k) {
        const std::string n = std::to_string(k);
        RegisterDef d{T::Holding, kExtStart + 2 * k, 1, "zone" + n + "_distance_mm", "mm",
                      "zone " + n + " alarm threshold", true, kZoneDistanceMinMm, kZoneDistanceMaxMm};
        m.push_back(d);
        RegisterDef h{T::Holding, kExtStart + 2 * k + 1, 1, "zone" + n + "_hysteresis_mm", "mm",
                      "zone " + n + " release hysteresis", true, 0, kZoneHysteresisMaxMm};
        m.push_back(h);
    }
    for (int k = 0; k < kMaxLines; ++k) {
        m.push_back({T::Coil, kExtStart + k, 1, "reset_line" + std::to_string(k), "",
                     "write 1: reset line " + std::to_string(k) + "'s counts (reads 0)", true, 0, 1});
    }
    m.push_back({T::Coil, kCoilResetAll, 1, "reset_all_lines", "", "write 1: reset every line's counts", true, 0, 1});
    m.push_back({T::Coil, kCoilResetLatches, 1, "reset_latches", "", "write 1: release latched zones", true, 0, 1});
    m.push_back({T::Coil, kCoilClearOverrides, 1, "clear_overrides", "",
                 "write 1: every zone back to the config's distance and hysteresis (the overrides written at run time, "
                 "kept in the state folder, are dropped)", true, 0, 1});
    for (int k = 0; k < kMaxZones; ++k)
        m.push_back({T::Discrete, kExtStart + k, 1, "zone" + std::to_string(k) + "_alarm", "", "zone alarms"});
    for (int k = 0; k < kMaxZones; ++k)
        m.push_back({T::Discrete, kExtStart + kMaxZones + k, 1, "zone" + std::to_string(k) + "_output", "",
                     "zone output energized"});
    m.push_back({T::Discrete, 112, 1, "healthy", "", "no fault and at least one good frame"});
    m.push_back({T::Discrete, 113, 1, "fault", "", "a fault is active"});
    m.push_back({T::Discrete, 114, 1, "calibration_loaded", "", "a calibration is loaded"});
    return m;
}

std::string register_map_json() {
    nlohmann::ordered_json j;
    j["map_version"] = kRegisterMapVersion;
    auto& regs = j["registers"] = nlohmann::ordered_json::array();
    for (const auto& r : register_map()) {
        nlohmann::ordered_json e{{"table", table_name(r.table)}, {"address", r.address}, {"words", r.words},
                                 {"name", r.name}, {"unit", r.unit}, {"meaning", r.meaning}, {"writable", r.writable}};
        if (r.writable && r.table == RegTable::Holding) e["limits"] = {r.min, r.max};
        regs.push_back(e);
    }
    auto& faults = j["fault_bits"] = nlohmann::ordered_json::array();
    for (const auto& f : kFaultTable)
        faults.push_back({{"bit", static_cast<int>(f.fault)}, {"code", f.code}, {"meaning", f.meaning}});
    return j.dump(2);
}

RegisterImage build_register_image(const Report& r, const ImageContext& ctx) {
    RegisterImage img;
    auto& in = img.input;
    uint16_t status = 0;
    const bool healthy = r.faults == 0 && r.frames_processed > 0;
    bool warn = false, stop = false;
    for (const auto& z : r.zones) {
        if (z.alarm && z.stop) stop = true;
        if (z.alarm && !z.stop) warn = true;
    }
    int ranged_objects = 0;
    for (const auto& o : r.objects) ranged_objects += o.distance_m.has_value();
    if (healthy) status |= 1u << 0;
    if (!r.objects.empty()) status |= 1u << 1;
    if (warn) status |= 1u << 2;
    if (stop) status |= 1u << 3;
    if (r.faults) status |= 1u << 4;
    if (r.calibration_loaded) status |= 1u << 5;
    in[0] = kRegisterMapVersion;
    in[1] = status;
    in[2] = static_cast<uint16_t>(r.frames_processed & 0xffff);
    in[3] = mm(r.nearest_m);
    put32(in, 4, r.frames_processed);
    in[6] = static_cast<uint16_t>(ranged_objects);
    in[7] = static_cast<uint16_t>(r.faults & 0xffff);
    put32(in, 8, r.events_total);
    in[10] = r.last_event ? static_cast<uint16_t>(r.last_event->line) : 65535;
    in[11] = r.last_event ? (r.last_event->in ? 1 : 2) : 0;
    in[12] = r.last_event ? static_cast<uint16_t>(r.last_event->track & 0xffff) : 0;
    put32(in, 13, r.last_event ? static_cast<uint64_t>(r.last_event->frame) : 0);
    for (size_t k = 0; k < r.lines.size() && k < kMaxLines; ++k) {
        put32(in, 16 + 4 * static_cast<int>(k), r.lines[k].in);
        put32(in, 18 + 4 * static_cast<int>(k), r.lines[k].out);
    }
    for (int k = 0; k < kNearestObjects; ++k) {
        const int a = kExtStart + 4 * k;
        if (static_cast<size_t>(k) < r.objects.size()) {
            const auto& o = r.objects[static_cast<size_t>(k)];
            in[static_cast<size_t>(a)] = mm(o.distance_m);
            const auto it = std::find(ctx.class_names.begin(), ctx.class_names.end(), o.class_name);
            in[static_cast<size_t>(a) + 1] =
                it == ctx.class_names.end() ? 65535 : static_cast<uint16_t>(it - ctx.class_names.begin());
            in[static_cast<size_t>(a) + 2] = static_cast<uint16_t>(o.id & 0xffff);
            in[static_cast<size_t>(a) + 3] = static_cast<uint16_t>(1u | (o.cut_off ? 2u : 0u));
        } else {
            in[static_cast<size_t>(a)] = 65535;
            in[static_cast<size_t>(a) + 1] = 65535;
        }
    }
    uint16_t alarm_bits = 0, output_bits = 0;
    for (size_t k = 0; k < kMaxZones; ++k) {
        if (k < r.zones.size()) {
            in[112 + k] = mm(r.zones[k].distance_m);
            if (r.zones[k].alarm) alarm_bits |= static_cast<uint16_t>(1u << k);
            if (r.zones[k].output_on) output_bits |= static_cast<uint16_t>(1u << k);
            img.discrete[k] = r.zones[k].alarm;
            img.discrete[kMaxZones + k] = r.zones[k].output_on;
        } else {
            in[112 + k] = 65535;
        }
    }
    in[128] = alarm_bits;
    in[129] = output_bits;
    in[130] = static_cast<uint16_t>(r.zones.size());
    in[131] = static_cast<uint16_t>(r.lines.size());
    in[132] = static_cast<uint16_t>(std::clamp(std::lround(ctx.fps * 100), 0L, 65535L));
    in[133] = static_cast<uint16_t>(std::clamp(std::lround(r.latency_ms * 100), 0L, 65535L));
    put32(in, 134, ctx.uptime_s);
    put32(in, 136, ctx.dropped_frames);
    img.discrete[32] = healthy;
    img.discrete[33] = r.faults != 0;
    img.discrete[34] = r.calibration_loaded;
    return img;
}

std::vector<uint16_t> holding_registers(const std::vector<ZoneSetting>& zones) {
    std::vector<uint16_t> h(kHoldingCount, 0);
    for (size_t k = 0; k < zones.size() && k < kMaxZones; ++k) {
        h[2 * k] = mm(zones[k].distance_m);
        h[2 * k + 1] = mm(zones[k].hysteresis_m);
    }
    return h;
}

}  // namespace ranged
