// Settings and commands that arrive from outside (Modbus writes, reset inputs) and the frame loop applies.
#pragma once

#include <cstdint>
#include <mutex>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace ranged {

struct ZoneSetting {
    ZoneSetting(std::string name_ = {}, double distance = 0, double hysteresis = 0)
        : name(std::move(name_)), distance_m(distance), hysteresis_m(hysteresis) {}
    std::string name;
    double distance_m = 0;
    double hysteresis_m = 0;
    // As an override (a value changed at run time, kept in the state folder's settings.json): who changed it,
    // when (UTC, ISO 8601), and the config's values it replaced. A config edited since is newer intent: at start
    // the override is dropped when the config's values are no longer those.
    std::string origin;
    std::string time_utc;
    std::optional<double> config_distance_m, config_hysteresis_m;
};

// The write rules of a zone setting changed at run time (the Modbus holding registers take exactly these, in
// mm) and of one restored from the state folder: 0.05 to 60 m, hysteresis 0 to 5 m.
constexpr double kZoneSettingDistanceMinM = 0.05, kZoneSettingDistanceMaxM = 60.0, kZoneSettingHysteresisMaxM = 5.0;
// The reason a setting breaks those rules (NaN and infinities included), or nullopt.
std::optional<std::string> zone_setting_problem(const ZoneSetting& setting);

// Thread-safe: servers write, the processing thread reads once per frame. Reads of the current values
// (Modbus holding registers) see a write at once, before the frame loop has applied it.
class ControlState {
public:
    explicit ControlState(std::vector<ZoneSetting> zones) : zones_(std::move(zones)) {}

    std::vector<ZoneSetting> zones() const {
        std::lock_guard<std::mutex> lock(mutex_);
        return zones_;
    }
    uint64_t version() const {
        std::lock_guard<std::mutex> lock(mutex_);
        return version_;
    }
    // Changes with every change of the zone settings, writes and resets alike: what outputs that publish the
    // effective config watch (version() counts writes only, which the frame loop applies).
    uint64_t settings_changes() const {
        std::lock_guard<std::mutex> lock(mutex_);
        return settings_changes_;
    }
    // `origin` says who wrote it, for the log and the overrides file ("modbus").
    void set_zone(size_t k, std::optional<double> distance_m, std::optional<double> hysteresis_m,
                  const std::string& origin = "modbus") {
        std::lock_guard<std::mutex> lock(mutex_);
        if (k >= zones_.size()) return;
        if (distance_m) zones_[k].distance_m = *distance_m;
        if (hysteresis_m) zones_[k].hysteresis_m = *hysteresis_m;
        zones_[k].origin = origin;
        ++version_;
        ++settings_changes_;
    }
    // Every zone back to these values (the config's), as one change; not counted as a write.
    void reset_zones(const std::vector<ZoneSetting>& zones) {
        std::lock_guard<std::mutex> lock(mutex_);
        zones_ = zones;
        ++settings_changes_;
    }
    void request_clear_overrides(const std::string& origin) {
        std::lock_guard<std::mutex> lock(mutex_);
        clear_overrides_ = origin;
    }
    // Who asked for the overrides to be cleared, once; empty when nobody did.
    std::string take_clear_overrides() {
        std::lock_guard<std::mutex> lock(mutex_);
        std::string r;
        r.swap(clear_overrides_);
        return r;
    }
    // Count resets: line index, or -1 for every line.
    void request_count_reset(int line) {
        std::lock_guard<std::mutex> lock(mutex_);
        count_resets_.push_back(line);
    }
    void request_latch_reset() {
        std::lock_guard<std::mutex> lock(mutex_);
        latch_reset_ = true;
    }
    std::vector<int> take_count_resets() {
        std::lock_guard<std::mutex> lock(mutex_);
        std::vector<int> out;
        out.swap(count_resets_);
        return out;
    }
    bool take_latch_reset() {
        std::lock_guard<std::mutex> lock(mutex_);
        const bool r = latch_reset_;
        latch_reset_ = false;
        return r;
    }

private:
    mutable std::mutex mutex_;
    std::vector<ZoneSetting> zones_;
    uint64_t version_ = 0;
    uint64_t settings_changes_ = 0;
    std::vector<int> count_resets_;
    bool latch_reset_ = false;
    std::string clear_overrides_;
};

}  // namespace ranged
