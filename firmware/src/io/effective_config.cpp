#include "io/effective_config.hpp"

namespace ranged {

namespace {
using nlohmann::ordered_json;

ordered_json point(const PointPx& p) { return ordered_json::array({p.x, p.y}); }

ordered_json override_note(const std::string& origin, const std::string& time_utc) {
    return {{"origin", origin}, {"time_utc", time_utc}};
}
}  // namespace

ordered_json with_zone_settings(ordered_json config, const std::vector<ZoneSetting>& zones, bool annotate_overrides,
                                const std::vector<LineSetting>& lines, const std::vector<ClassSetting>& classes,
                                const CameraSetting& camera) {
    // Exposure and gain set at run time are the camera URI's options: its source (or the stereo pair's) with them.
    if (!camera.empty())
        for (const char* table : {"camera", "stereo"})
            if (config.contains(table) && config[table].is_object())
                for (const char* key : {"source", "left", "right"})
                    if (config[table].contains(key) && config[table][key].is_string()) {
                        auto& v = config[table][key];
                        v = uri_with_camera_setting(v.get<std::string>(), camera);
                        if (annotate_overrides)
                            config[table]["override"] = override_note(camera.origin, camera.time_utc);
                    }
    if (config.contains("zone") && config["zone"].is_array())
        for (auto& z : config["zone"])
            for (const auto& s : zones)
                if (z.value("name", std::string()) == s.name) {
                    z["distance_m"] = s.distance_m;
                    z["hysteresis_m"] = s.hysteresis_m;
                    if (!s.region_px.empty()) {
                        z["region_px"] = ordered_json::array();
                        for (const auto& p : s.region_px) z["region_px"].push_back(point(p));
                    } else {
                        z.erase("region_px");  // the whole image
                    }
                    if (annotate_overrides && !s.origin.empty()) z["override"] = override_note(s.origin, s.time_utc);
                }
    if (config.contains("line") && config["line"].is_array())
        for (auto& l : config["line"])
            for (const auto& s : lines)
                if (l.value("name", std::string()) == s.name) {
                    l["from_px"] = point(s.from_px);
                    l["to_px"] = point(s.to_px);
                    if (annotate_overrides && !s.origin.empty()) l["override"] = override_note(s.origin, s.time_utc);
                }
    if (!classes.empty() && (!config.contains("object") || !config["object"].is_array()))
        config["object"] = ordered_json::array();
    for (const auto& c : classes) {
        ordered_json* target = nullptr;
        for (auto& o : config["object"])
            if (o.value("name", std::string()) == c.name) target = &o;
        if (!target) {
            config["object"].push_back({{"name", c.name}});
            target = &config["object"].back();
        }
        ordered_json& o = *target;
        o["method"] = "hsv";
        o["hsv_min"] = c.hsv_min;
        o["hsv_max"] = c.hsv_max;
        o.erase("hsv_ranges");
        o["size_m"] = c.size_m;
        if (c.other_size_m) o["other_size_m"] = *c.other_size_m;
        else o.erase("other_size_m");
        o["shape"] = shape_name(c.shape);
        if (annotate_overrides) o["override"] = override_note(c.origin, c.time_utc);
    }
    return config;
}

}  // namespace ranged
