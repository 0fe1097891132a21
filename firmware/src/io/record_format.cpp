// Record formats. Values are rounded to their resolution (mm, ms) so records compare across runs.
#include "io/record_format.hpp"

#include <cmath>
#include <cstdio>

#include <nlohmann/json.hpp>

namespace ranged {

namespace {
// Divide by the power of ten (not multiply by a step) so 4.967 prints as 4.967, not 4.9670000000000005.
double round_to(double x, double step) { const double per = std::round(1.0 / step); return std::round(x * per) / per; }

nlohmann::ordered_json opt_m(const std::optional<double>& v) {
    return v ? nlohmann::ordered_json(round_to(*v, 0.001)) : nlohmann::ordered_json(nullptr);
}
}  // namespace

std::string format_json_record(const Report& r) {
    nlohmann::ordered_json j;
    j["frame"] = r.frame;
    j["time_s"] = round_to(r.time_s, 0.001);
    j["latency_ms"] = round_to(r.latency_ms, 0.01);
    j["nearest_m"] = opt_m(r.nearest_m);
    auto& objs = j["objects"] = nlohmann::ordered_json::array();
    for (const auto& o : r.objects) {
        nlohmann::ordered_json jo;
        jo["id"] = o.id;
        jo["class"] = o.class_name;
        jo["distance_m"] = opt_m(o.distance_m);
        jo["bbox"] = {o.bbox.x, o.bbox.y, o.bbox.width, o.bbox.height};
        if (o.cut_off) jo["cut_off"] = true;
        if (o.extent_px) jo["extent_px"] = round_to(*o.extent_px, 0.01);
        if (o.extent_sd_px) jo["extent_sd_px"] = round_to(*o.extent_sd_px, 0.001);
        if (o.marker_id) jo["marker_id"] = *o.marker_id;
        objs.push_back(jo);
    }
    auto& lines = j["lines"] = nlohmann::ordered_json::array();
    for (const auto& l : r.lines) lines.push_back({{"name", l.name}, {"in", l.in}, {"out", l.out}});
    // Only on a record with crossings, so that the others stay as they were; each line's count rises on it.
    if (!r.events.empty()) {
        auto& events = j["events"] = nlohmann::ordered_json::array();
        for (const auto& e : r.events) {
            const std::string line = e.line >= 0 && static_cast<size_t>(e.line) < r.lines.size()
                                         ? r.lines[static_cast<size_t>(e.line)].name : std::to_string(e.line);
            events.push_back({{"line", line}, {"dir", e.in ? "in" : "out"}, {"track", e.track}, {"frame", e.frame}});
        }
    }
    auto& zones = j["zones"] = nlohmann::ordered_json::array();
    for (const auto& z : r.zones) {
        zones.push_back(
            {{"name", z.name}, {"alarm", z.alarm}, {"distance_m", opt_m(z.distance_m)}, {"output", z.output_on ? "on" : "off"}});
    }
    j["faults"] = fault_codes(r.faults);
    // Only while a fault is active, so that a record of a sensor that is well stays as it was.
    if (r.faults) {
        auto& causes = j["fault_causes"] = nlohmann::ordered_json::object();
        for (const auto& info : kFaultTable)
            if (r.faults & fault_bit(info.fault)) causes[info.code] = cause_of(r.fault_causes, info.fault);
    }
    return j.dump();
}

uint8_t nmea_checksum(const std::string& body) {
    uint8_t cs = 0;
    for (unsigned char c : body) cs ^= c;
    return cs;
}

std::string format_ascii_sentence(const Report& r) {
    uint32_t zone_bits = 0;
    for (size_t k = 0; k < r.zones.size() && k < 32; ++k)
        if (r.zones[k].alarm) zone_bits |= 1u << k;
    uint64_t in_total = 0, out_total = 0;
    for (const auto& l : r.lines) in_total += l.in, out_total += l.out;
    std::string nearest;
    if (r.nearest_m) nearest = std::to_string(static_cast<long>(std::lround(*r.nearest_m * 1000.0)));
    std::string body = "RNG," + std::to_string(r.frame) + "," + nearest + "," + std::to_string(zone_bits) + "," +
                       std::to_string(in_total) + "," + std::to_string(out_total) + "," + std::to_string(r.faults);
    auto sentence = [](const std::string& b) {
        char cs[4];
        std::snprintf(cs, sizeof cs, "%02X", nmea_checksum(b));
        return "$" + b + "*" + cs + "\r\n";
    };
    std::string out = sentence(body);
    // A crossing: one $RNGEV sentence each after the frame's $RNG (readers that know only $RNG skip them).
    for (const auto& e : r.events)
        out += sentence("RNGEV," + std::to_string(e.frame) + "," + std::to_string(e.line) + "," + (e.in ? "in" : "out") +
                        "," + std::to_string(e.track));
    return out;
}

}  // namespace ranged
