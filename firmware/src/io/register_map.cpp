// Register map: the core of DESIGN section 6.
#include "io/register_map.hpp"

#include <nlohmann/json.hpp>

#include "common/faults.hpp"

namespace ranged {

std::vector<RegisterDef> register_map() {
    std::vector<RegisterDef> m = {
        {"input", 0, 1, "map_version", "", "register map version (1)"},
        {"input", 1, 1, "status", "bits",
         "bit 0 healthy, 1 object present, 2 a warn zone alarms, 3 a stop zone alarms, 4 fault, 5 calibration loaded"},
        {"input", 2, 1, "heartbeat", "", "+1 per processed frame, wraps at 65535"},
        {"input", 3, 1, "nearest_mm", "mm", "nearest distance (65535 = nothing measured)"},
        {"input", 4, 2, "frames_processed", "", "frames processed (32 bits, high word first)"},
        {"input", 6, 1, "objects", "", "objects measured in this frame"},
        {"input", 7, 1, "fault_bits", "bits", "fault bits, one per code of the fault table"},
    };
    for (int k = 0; k < 16; ++k) {
        m.push_back({"input", 16 + 4 * k, 2, "line" + std::to_string(k) + "_in", "", "line " + std::to_string(k) + " (config order): count in"});
        m.push_back({"input", 18 + 4 * k, 2, "line" + std::to_string(k) + "_out", "", "line " + std::to_string(k) + ": count out"});
    }
    return m;
}

std::string register_map_json() {
    nlohmann::ordered_json j;
    j["map_version"] = kRegisterMapVersion;
    auto& regs = j["registers"] = nlohmann::ordered_json::array();
    for (const auto& r : register_map()) {
        regs.push_back({{"table", r.table}, {"address", r.address}, {"words", r.words}, {"name", r.name},
                        {"unit", r.unit}, {"meaning", r.meaning}});
    }
    auto& faults = j["fault_bits"] = nlohmann::ordered_json::array();
    for (const auto& f : kFaultTable)
        faults.push_back({{"bit", static_cast<int>(f.fault)}, {"code", f.code}, {"meaning", f.meaning}});
    return j.dump(2);
}

}  // namespace ranged
