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

std::vector<ZoneSetting> StateStore::load_settings(std::string& error) const {
    if (!enabled()) return {};
    auto text = read("settings.json", error);
    if (!text) return {};
    return parse_settings(*text, folder_ + "/settings.json", error);
}

std::vector<ZoneSetting> StateStore::parse_settings(const std::string& text, const std::string& where,
                                                    std::string& error) {
    std::vector<ZoneSetting> out;
    try {
        const auto j = nlohmann::json::parse(text);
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
            }
            // The same rules as a write over Modbus: a saved value is applied only if it could have been written.
            if (auto why = zone_setting_problem(s)) throw std::runtime_error("zone " + s.name + ": " + *why);
            out.push_back(s);
        }
    } catch (const std::exception& e) {
        error = where + ": damaged, the config's values apply (" + e.what() + ")";
        out.clear();
    }
    return out;
}

bool StateStore::save_settings(const std::vector<ZoneSetting>& zones, std::string& error) const {
    nlohmann::ordered_json j;
    j["zones"] = nlohmann::ordered_json::array();
    for (const auto& z : zones) {
        nlohmann::ordered_json e = {{"name", z.name}, {"distance_m", z.distance_m}, {"hysteresis_m", z.hysteresis_m}};
        if (!z.origin.empty()) e["origin"] = z.origin;
        if (!z.time_utc.empty()) e["time"] = z.time_utc;
        if (z.config_distance_m || z.config_hysteresis_m) {
            e["config"] = nlohmann::ordered_json::object();
            if (z.config_distance_m) e["config"]["distance_m"] = *z.config_distance_m;
            if (z.config_hysteresis_m) e["config"]["hysteresis_m"] = *z.config_hysteresis_m;
        }
        j["zones"].push_back(e);
    }
    return write_atomic("settings.json", j.dump(2) + "\n", error);
}

}  // namespace ranged
