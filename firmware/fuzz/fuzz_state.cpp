// libFuzzer target: any bytes as counts.json or settings.json must be taken whole or refused whole with a
// reason; a count outside 0..2^32-1, or a zone, line or class setting the write rules refuse, never comes through.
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
    const auto o = ranged::StateStore::parse_overrides(text, "settings.json", error);
    if (!o.empty() && !error.empty()) __builtin_trap();
    for (const auto& z : o.zones)
        if (ranged::zone_setting_problem(z) || (z.config_region_px && ranged::region_problem(z.region_px, 1 << 16, 1 << 16)))
            __builtin_trap();
    for (const auto& l : o.lines)
        if (ranged::line_problem(l.from_px, l.to_px, 1 << 16, 1 << 16)) __builtin_trap();
    for (const auto& c : o.classes)
        if (ranged::class_setting_problem(c)) __builtin_trap();
    return 0;
}
