// The effective config as outputs publish it (MQTT's config topic, the web page's /api/config): the config
// file's keys as JSON, with what is in effect now over them: each [[zone]]'s thresholds and region, each
// [[line]]'s end points, the classes taught from the web page (Modbus, MQTT and HTTP writes, the overrides
// restored at start or cleared since).
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/control.hpp"

namespace ranged {

// `annotate_overrides`: a value written at run time also says who wrote it and when ("override").
nlohmann::ordered_json with_zone_settings(nlohmann::ordered_json config, const std::vector<ZoneSetting>& zones,
                                          bool annotate_overrides, const std::vector<LineSetting>& lines = {},
                                          const std::vector<ClassSetting>& classes = {},
                                          const CameraSetting& camera = {});

// All of it from the control state.
inline nlohmann::ordered_json effective_config(nlohmann::ordered_json config, const ControlState& control,
                                               bool annotate_overrides) {
    return with_zone_settings(std::move(config), control.zones(), annotate_overrides, control.lines(),
                              control.classes(), control.camera());
}

}  // namespace ranged
