// State files are small JSON documents; a damaged one is reported and ignored, never fatal.
#include "app/state_store.hpp"

#include <cerrno>
#include <cstring>
#include <fcntl.h>
#include <filesystem>
#include <fstream>
#include <sstream>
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
    std::ifstream in(path);
    if (!in) return std::nullopt;  // no state yet: not an error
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
    try {
        const auto j = nlohmann::json::parse(*text);
        for (const auto& l : j.at("lines"))
            out.push_back({l.at("name").get<std::string>(), l.at("in").get<uint32_t>(), l.at("out").get<uint32_t>()});
    } catch (const std::exception& e) {
        error = folder_ + "/counts.json: damaged, counts start at zero (" + e.what() + ")";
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

std::vector<ZoneSetting> StateStore::load_settings(std::string& error) const {
    std::vector<ZoneSetting> out;
    if (!enabled()) return out;
    auto text = read("settings.json", error);
    if (!text) return out;
    try {
        const auto j = nlohmann::json::parse(*text);
        for (const auto& z : j.at("zones"))
            out.push_back({z.at("name").get<std::string>(), z.at("distance_m").get<double>(),
                           z.at("hysteresis_m").get<double>()});
    } catch (const std::exception& e) {
        error = folder_ + "/settings.json: damaged, the config's values apply (" + e.what() + ")";
        out.clear();
    }
    return out;
}

bool StateStore::save_settings(const std::vector<ZoneSetting>& zones, std::string& error) const {
    nlohmann::ordered_json j;
    j["zones"] = nlohmann::ordered_json::array();
    for (const auto& z : zones)
        j["zones"].push_back({{"name", z.name}, {"distance_m", z.distance_m}, {"hysteresis_m", z.hysteresis_m}});
    return write_atomic("settings.json", j.dump(2) + "\n", error);
}

}  // namespace ranged
