#include "io/effective_config.hpp"

namespace ranged {

nlohmann::ordered_json with_zone_settings(nlohmann::ordered_json config, const std::vector<ZoneSetting>& zones,
                                          bool annotate_overrides) {
    if (!config.contains("zone") || !config["zone"].is_array()) return config;
    for (auto& z : config["zone"])
        for (const auto& s : zones)
            if (z.value("name", std::string()) == s.name) {
                z["distance_m"] = s.distance_m;
                z["hysteresis_m"] = s.hysteresis_m;
                if (annotate_overrides && !s.origin.empty())
                    z["override"] = {{"origin", s.origin}, {"time_utc", s.time_utc}};
            }
    return config;
}

}  // namespace ranged
