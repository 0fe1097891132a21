// libFuzzer target: any bytes as a ranged.toml must give a config or problems naming file, line and key;
// never a crash, a hang or an exception out of the loader (toml++, the schema walk, the rules).
#include <cstddef>
#include <cstdint>
#include <string>

#include "config/config.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string text(reinterpret_cast<const char*>(data), size);
    const ranged::LoadResult r = ranged::load_config_text(text, "fuzz.toml");
    for (const auto& p : r.problems)
        if (p.file != "fuzz.toml" || p.key.empty() || p.message.empty()) __builtin_trap();
    return 0;
}
