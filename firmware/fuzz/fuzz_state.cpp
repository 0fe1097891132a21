// libFuzzer target: any bytes as counts.json or settings.json must be taken whole or refused whole with a
// reason; a count outside 0..2^32-1 or a setting the Modbus write rules refuse never comes through.
#include <cstddef>
#include <cstdint>
#include <string>

#include "app/state_store.hpp"
#include "common/control.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string text(reinterpret_cast<const char*>(data), size);
    std::string error;
    const auto counts = ranged::StateStore::parse_counts(text, "counts.json", error);
    if (!counts.empty() && !error.empty()) __builtin_trap();  // all or nothing
    error.clear();
    const auto zones = ranged::StateStore::parse_settings(text, "settings.json", error);
    if (!zones.empty() && !error.empty()) __builtin_trap();
    for (const auto& z : zones)
        if (ranged::zone_setting_problem(z)) __builtin_trap();
    return 0;
}
