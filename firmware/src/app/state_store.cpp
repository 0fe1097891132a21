// State files are small JSON documents; a damaged one is reported and ignored, never fatal.
#include "app/state_store.hpp"

#include <cerrno>
#include <climits>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fcntl.h>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <unistd.h>

#include <nlohmann/json.hpp>

namespace ranged {

namespace fs = std::filesystem;

bool StateStore::prepare(std::string& error) const {
    std::error_code ec;
    fs::create_directories(folder_, ec);
    if (ec || !fs::is_directory(folder_)) {
        error = folder_ + ": cannot create the state folder: " + ec.message();
        return false;
    }
    return true;
}

bool StateStore::write_atomic(const std::string& name, const std::string& text, std::string& error) const {
    const std::string path = folder_ + "/" + name;
    const std::string tmp = path + ".tmp";
    const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd < 0) {
        error = tmp + ": " + std::strerror(errno);
        return false;
    }
    bool ok = ::write(fd, text.data(), text.size()) == static_cast<ssize_t>(text.size());
    ok = ok && ::fsync(fd) == 0;
    ::close(fd);
    ok = ok && ::rename(tmp.c_str(), path.c_str()) == 0;
    if (ok) {
        // The rename is durable only once the folder itself is on disk.
        const int dfd = ::open(folder_.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
        if (dfd >= 0) {
            ::fsync(dfd);
            ::close(dfd);
        }
    }
    if (!ok) error = path + ": " + std::strerror(errno);
    return ok;
}

std::optional<std::string> StateStore::read(const std::string& name, std::string& error) const {
    const std::string path = folder_ + "/" + name;
    // Only a file that is not there is "no state yet"; one that is there but cannot be read (a symlink loop, no
    // permission, a folder by that name) is an error, or counts would silently restart at zero and overwrite it.
    std::error_code ec;
    const auto st = fs::symlink_status(path, ec);
    if (ec || st.type() == fs::file_type::not_found) {
        if (ec && ec != std::errc::no_such_file_or_directory) error = path + ": cannot read: " + ec.message();
        return std::nullopt;
    }
    if (!fs::is_regular_file(path, ec)) {
        error = path + ": cannot read: " + (ec ? ec.message() : std::string("not a regular file"));
        return std::nullopt;
    }
    // What this daemon writes is a few hundred bytes; anything near a megabyte is not its state.
    const auto bytes = fs::file_size(path, ec);
    if (!ec && bytes > kMaxStateBytes) {
        error = path + ": cannot read: " + std::to_string(bytes) + " bytes, over the " + std::to_string(kMaxStateBytes) +
                " a state file may have";
        return std::nullopt;
    }
    std::ifstream in(path);
    if (!in) {
        error = path + ": cannot read: " + std::strerror(errno);
        return std::nullopt;
    }
    std::ostringstream ss;
    ss << in.rdbuf();
    if (!in.good() && !in.eof()) {
        error = path + ": cannot read";
        return std::nullopt;
    }
    return ss.str();
}

std::vector<LineReport> StateStore::load_counts(std::string& error) const {
    std::vector<LineReport> out;
    if (!enabled()) return out;
    auto text = read("counts.json", error);
    if (!text) return out;
    return parse_counts(*text, folder_ + "/counts.json", error);
}

std::vector<LineReport> StateStore::parse_counts(const std::string& text, const std::string& where, std::string& error) {
    std::vector<LineReport> out;
    try {
        const auto j = nlohmann::json::parse(text);
        // A count is a whole number a 32-bit register holds: -1, 4294967296 or 1e20 must not wrap or truncate.
        auto count = [](const nlohmann::json& v, const char* key) -> uint32_t {
            const auto& x = v.at(key);
            if (!x.is_number_unsigned() || x.get<uint64_t>() > UINT32_MAX)
                throw std::runtime_error(std::string(key) + ": " + x.dump() + " is not a count from 0 to 4294967295");
            return static_cast<uint32_t>(x.get<uint64_t>());
        };
        for (const auto& l : j.at("lines")) out.push_back({l.at("name").get<std::string>(), count(l, "in"), count(l, "out")});
    } catch (const std::exception& e) {
        error = where + ": damaged, counts start at zero (" + e.what() + ")";
        out.clear();
    }
    return out;
}

bool StateStore::save_counts(const std::vector<LineReport>& counts, std::string& error) const {
    nlohmann::ordered_json j;
    j["lines"] = nlohmann::ordered_json::array();
    for (const auto& l : counts) j["lines"].push_back({{"name", l.name}, {"in", l.in}, {"out", l.out}});
    return write_atomic("counts.json", j.dump(2) + "\n", error);
}

bool StateStore::keep_aside(const std::string& name, std::string& kept) const {
    const std::string path = folder_ + "/" + name;
    kept = path + ".refused";
    std::error_code ec;
    fs::rename(path, kept, ec);
    return !ec;
}

Overrides StateStore::load_overrides(std::string& error) const {
    if (!enabled()) return {};
    auto text = read("settings.json", error);
    if (!text) return {};
    return parse_overrides(*text, folder_ + "/settings.json", error);
}

namespace {

using nlohmann::json;
using nlohmann::ordered_json;

// A saved region or point is checked against no image (its size is not known before the first frame): the
// count of points and their being finite and not negative. The frame loop checks them against the frame.
constexpr int kAnyImagePx = 1 << 16;

PointPx point_from(const json& j) {
    if (!j.is_array() || j.size() != 2 || !j[0].is_number() || !j[1].is_number())
        throw std::runtime_error("expected a point [x, y], found " + j.dump());
    return {j[0].get<double>(), j[1].get<double>()};
}

std::vector<PointPx> region_from(const json& j, const std::string& who) {
    if (!j.is_array()) throw std::runtime_error(who + ": region_px: expected a list of points");
    std::vector<PointPx> out;
    for (const auto& p : j) out.push_back(point_from(p));
    if (auto why = region_problem(out, kAnyImagePx, kAnyImagePx)) throw std::runtime_error(who + ": region_px: " + *why);
    return out;
}

ordered_json point_json(const PointPx& p) { return ordered_json::array({p.x, p.y}); }
ordered_json region_json(const std::vector<PointPx>& r) {
    ordered_json out = ordered_json::array();
    for (const auto& p : r) out.push_back(point_json(p));
    return out;
}

ObjectShape shape_from(const std::string& s) {
    if (auto o = shape_named(s)) return *o;
    throw std::runtime_error("shape: expected rectangle, ellipse or any, found \"" + s + "\"");
}
DetectMethod method_from(const std::string& s) {
    if (auto m = method_named(s)) return *m;
    throw std::runtime_error("method: expected hsv, difference, marker or edges, found \"" + s + "\"");
}
// A whole number from 0 to `top` (a float, a negative or a huge number is refused, never wrapped).
int whole(const json& j, int64_t top, const std::string& what) {
    if (!j.is_number_integer() || (j.is_number_unsigned() ? j.get<uint64_t>() > static_cast<uint64_t>(top)
                                                            : (j.get<int64_t>() < 0 || j.get<int64_t>() > top)))
        throw std::runtime_error(what + ": expected a whole number from 0 to " + std::to_string(top) + ", found " + j.dump());
    return static_cast<int>(j.get<int64_t>());
}

std::array<int, 3> hsv_from(const json& j) {
    if (!j.is_array() || j.size() != 3) throw std::runtime_error("expected [h, s, v], found " + j.dump());
    return {whole(j[0], 255, "h"), whole(j[1], 255, "s"), whole(j[2], 255, "v")};
}

// The taught keys of a class as the file keeps them (the config's class an override replaced).
ordered_json taught_json(const ObjectClass& c) {
    ordered_json j = {{"method", method_name(c.method)}, {"hsv_min", c.hsv_min}, {"hsv_max", c.hsv_max},
                      {"size_m", c.size_m}, {"shape", shape_name(c.shape)}};
    if (!c.extra_ranges.empty()) j["hsv_ranges"] = c.extra_ranges;
    if (c.other_size_m) j["other_size_m"] = *c.other_size_m;
    return j;
}
ObjectClass taught_from(const json& j) {
    ObjectClass c;
    c.method = method_from(j.at("method").get<std::string>());
    c.hsv_min = hsv_from(j.at("hsv_min"));
    c.hsv_max = hsv_from(j.at("hsv_max"));
    c.size_m = j.at("size_m").get<double>();
    c.shape = shape_from(j.value("shape", std::string("any")));
    if (j.contains("hsv_ranges"))
        for (const auto& r : j.at("hsv_ranges")) {
            if (!r.is_array() || r.size() != 6) throw std::runtime_error("hsv_ranges: expected [h, s, v, h, s, v] each");
            std::array<int, 6> a{};
            for (size_t i = 0; i < 6; ++i) a[i] = whole(r[i], 255, "hsv_ranges");
            c.extra_ranges.push_back(a);
        }
    if (j.contains("other_size_m")) c.other_size_m = j.at("other_size_m").get<double>();
    return c;
}

}  // namespace

Overrides StateStore::parse_overrides(const std::string& text, const std::string& where, std::string& error) {
    Overrides out;
    try {
        const auto j = json::parse(text);
        for (const auto& z : j.at("zones")) {
            ZoneSetting s{z.at("name").get<std::string>(), z.at("distance_m").get<double>(),
                          z.at("hysteresis_m").get<double>()};
            // What an override says of itself (files written before these were kept have none).
            if (z.contains("origin")) s.origin = z.at("origin").get<std::string>();
            if (z.contains("time")) s.time_utc = z.at("time").get<std::string>();
            if (z.contains("config")) {
                const auto& c = z.at("config");
                if (c.contains("distance_m")) s.config_distance_m = c.at("distance_m").get<double>();
                if (c.contains("hysteresis_m")) s.config_hysteresis_m = c.at("hysteresis_m").get<double>();
                if (c.contains("region_px")) {
                    // The config's region may be the whole image: an empty list.
                    s.config_region_px.emplace();
                    for (const auto& p : c.at("region_px")) s.config_region_px->push_back(point_from(p));
                }
            }
            if (z.contains("region_px")) {
                s.region_px = region_from(z.at("region_px"), "zone " + s.name);
                if (!s.config_region_px) s.config_region_px.emplace();
            }
            // The same rules as a write over Modbus: a saved value is applied only if it could have been written.
            if (auto why = zone_setting_problem(s)) throw std::runtime_error("zone " + s.name + ": " + *why);
            out.zones.push_back(s);
        }
        // Files from before lines and classes were kept have neither.
        if (j.contains("lines"))
            for (const auto& l : j.at("lines")) {
                LineSetting s;
                s.name = l.at("name").get<std::string>();
                s.from_px = point_from(l.at("from_px"));
                s.to_px = point_from(l.at("to_px"));
                s.origin = l.value("origin", std::string());
                s.time_utc = l.value("time", std::string());
                if (l.contains("config"))
                    s.config_px = std::make_pair(point_from(l.at("config").at("from_px")),
                                                 point_from(l.at("config").at("to_px")));
                if (auto why = line_problem(s.from_px, s.to_px, kAnyImagePx, kAnyImagePx))
                    throw std::runtime_error("line " + s.name + ": " + *why);
                out.lines.push_back(s);
            }
        if (j.contains("objects"))
            for (const auto& o : j.at("objects")) {
                ClassSetting s;
                s.name = o.at("name").get<std::string>();
                s.hsv_min = hsv_from(o.at("hsv_min"));
                s.hsv_max = hsv_from(o.at("hsv_max"));
                s.size_m = o.at("size_m").get<double>();
                if (o.contains("other_size_m")) s.other_size_m = o.at("other_size_m").get<double>();
                s.shape = shape_from(o.value("shape", std::string("any")));
                s.origin = o.value("origin", std::string());
                s.time_utc = o.value("time", std::string());
                if (o.contains("config") && !o.at("config").is_null()) s.config_class = taught_from(o.at("config"));
                if (auto why = class_setting_problem(s)) throw std::runtime_error("object " + s.name + ": " + *why);
                out.classes.push_back(s);
            }
        if (j.contains("camera")) {
            const auto& c = j.at("camera");
            CameraSetting s;
            if (c.contains("exposure_us")) s.exposure_us = whole(c.at("exposure_us"), 100000000, "camera: exposure_us");
            if (c.contains("gain")) s.gain = c.at("gain").get<double>();
            s.origin = c.value("origin", std::string());
            s.time_utc = c.value("time", std::string());
            if (auto why = camera_setting_problem(s)) throw std::runtime_error("camera: " + *why);
            out.camera = s;
        }
    } catch (const std::exception& e) {
        error = where + ": damaged, the config's values apply (" + e.what() + ")";
        out = {};
    }
    return out;
}

bool StateStore::save_overrides(const Overrides& o, std::string& error) const {
    ordered_json j;
    j["zones"] = ordered_json::array();
    for (const auto& z : o.zones) {
        ordered_json e = {{"name", z.name}, {"distance_m", z.distance_m}, {"hysteresis_m", z.hysteresis_m}};
        if (z.config_region_px) e["region_px"] = region_json(z.region_px);
        if (!z.origin.empty()) e["origin"] = z.origin;
        if (!z.time_utc.empty()) e["time"] = z.time_utc;
        if (z.config_distance_m || z.config_hysteresis_m || z.config_region_px) {
            e["config"] = ordered_json::object();
            if (z.config_distance_m) e["config"]["distance_m"] = *z.config_distance_m;
            if (z.config_hysteresis_m) e["config"]["hysteresis_m"] = *z.config_hysteresis_m;
            if (z.config_region_px) e["config"]["region_px"] = region_json(*z.config_region_px);
        }
        j["zones"].push_back(e);
    }
    if (!o.lines.empty()) {
        j["lines"] = ordered_json::array();
        for (const auto& l : o.lines) {
            ordered_json e = {{"name", l.name}, {"from_px", point_json(l.from_px)}, {"to_px", point_json(l.to_px)}};
            if (!l.origin.empty()) e["origin"] = l.origin;
            if (!l.time_utc.empty()) e["time"] = l.time_utc;
            if (l.config_px)
                e["config"] = {{"from_px", point_json(l.config_px->first)}, {"to_px", point_json(l.config_px->second)}};
            j["lines"].push_back(e);
        }
    }
    if (!o.classes.empty()) {
        j["objects"] = ordered_json::array();
        for (const auto& c : o.classes) {
            ordered_json e = {{"name", c.name}, {"method", "hsv"}, {"hsv_min", c.hsv_min}, {"hsv_max", c.hsv_max},
                              {"size_m", c.size_m}};
            if (c.other_size_m) e["other_size_m"] = *c.other_size_m;
            e["shape"] = shape_name(c.shape);
            if (!c.origin.empty()) e["origin"] = c.origin;
            if (!c.time_utc.empty()) e["time"] = c.time_utc;
            e["config"] = c.config_class ? taught_json(*c.config_class) : ordered_json(nullptr);
            j["objects"].push_back(e);
        }
    }
    if (o.camera) {
        ordered_json c = ordered_json::object();
        if (o.camera->exposure_us) c["exposure_us"] = *o.camera->exposure_us;
        if (o.camera->gain) c["gain"] = *o.camera->gain;
        if (!o.camera->origin.empty()) c["origin"] = o.camera->origin;
        if (!o.camera->time_utc.empty()) c["time"] = o.camera->time_utc;
        j["camera"] = c;
    }
    return write_atomic("settings.json", j.dump(2) + "\n", error);
}

}  // namespace ranged
