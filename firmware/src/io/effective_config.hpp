// The effective config as outputs publish it (MQTT's config topic, the web page's /api/config): the config
// file's keys as JSON, with each [[zone]]'s thresholds as they are in effect now (Modbus, MQTT and HTTP
// writes, the overrides restored at start or cleared since).
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/control.hpp"

namespace ranged {

// `annotate_overrides`: a zone written at run time also says who wrote it and when ("override").
nlohmann::ordered_json with_zone_settings(nlohmann::ordered_json config, const std::vector<ZoneSetting>& zones,
                                          bool annotate_overrides);

}  // namespace ranged
