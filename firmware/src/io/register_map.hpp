// The one definition of the Modbus register map: --print-register-map, docs/modbus.md and the servers use it.
#pragma once

#include <string>
#include <vector>

namespace ranged {

struct RegisterDef {
    const char* table;  // "input", "holding", "coil", "discrete"
    int address;
    int words;          // 2: a 32-bit value, high word first
    std::string name;
    std::string unit;
    std::string meaning;
};

constexpr int kRegisterMapVersion = 1;

std::vector<RegisterDef> register_map();
std::string register_map_json();

}  // namespace ranged
