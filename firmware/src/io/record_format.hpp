// Text forms of a Report: the JSON record and the $RNG serial sentence (docs/protocol.md).
#pragma once

#include <string>

#include "common/report.hpp"

namespace ranged {

std::string format_json_record(const Report& r);

// $RNG,<frame>,<nearest_mm>,<zone_bits>,<in_total>,<out_total>,<fault_bits>*<CS>\r\n
std::string format_ascii_sentence(const Report& r);

// XOR of the bytes between '$' and '*', as in NMEA 0183.
uint8_t nmea_checksum(const std::string& body);

}  // namespace ranged
