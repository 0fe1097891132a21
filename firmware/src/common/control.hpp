// Settings and commands that arrive from outside (Modbus writes, reset inputs) and the frame loop applies.
#pragma once

#include <algorithm>
#include <array>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "config/config.hpp"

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
    // The region the zone watches (empty: the whole image), drawn on the web page; as an override, with the
    // config's region it replaced (unset when the override leaves the region alone).
    std::vector<PointPx> region_px;
    std::optional<std::vector<PointPx>> config_region_px;
};

// A counting line's end points, drawn on the web page; as an override, with the config's it replaced.
struct LineSetting {
    std::string name;
    PointPx from_px, to_px;
    std::string origin, time_utc;
    std::optional<std::pair<PointPx, PointPx>> config_px;
};

// An object class taught from the web page (a colour class proposed from a box dragged around the object):
// the keys the proposal sets, over the config's class of that name, or a new class when the config has none.
struct ClassSetting {
    std::string name;
    std::array<int, 3> hsv_min{0, 0, 0}, hsv_max{179, 255, 255};
    double size_m = 0;
    std::optional<double> other_size_m;
    ObjectShape shape = ObjectShape::Any;
    std::string origin, time_utc;
    // The config's class it replaced, as those keys were (unset: the config had no class of that name).
    std::optional<ObjectClass> config_class;
};

// A camera's exposure and gain set from the web page; unset keeps the camera's own (the URI's options).
struct CameraSetting {
    std::optional<int> exposure_us;
    std::optional<double> gain;
    std::string origin, time_utc;
    bool empty() const { return !exposure_us && !gain; }
};
// exposure_us 1 to 10000000; gain 0 to 1000000 (V4L2's driver units; libcamera's analogue gain checks its own).
std::optional<std::string> camera_setting_problem(const CameraSetting& setting);
// A camera URI with exposure_us and gain set in its options (replaced where it has them, else added).
std::string uri_with_camera_setting(const std::string& uri, const CameraSetting& setting);

// The write rules of a zone setting changed at run time (the Modbus holding registers take exactly these, in
// mm) and of one restored from the state folder: 0.05 to 60 m, hysteresis 0 to 5 m.
constexpr double kZoneSettingDistanceMinM = 0.05, kZoneSettingDistanceMaxM = 60.0, kZoneSettingHysteresisMaxM = 5.0;
// The reason a setting breaks those rules (NaN and infinities included), or nullopt.
std::optional<std::string> zone_setting_problem(const ZoneSetting& setting);
// A region drawn at run time: 3 to 64 points inside the image (edges included), enclosing at least 16 px².
constexpr size_t kRegionMaxPoints = 64;
std::optional<std::string> region_problem(const std::vector<PointPx>& region, int width_px, int height_px);
// A line drawn at run time: both ends inside the image, at least 4 px apart.
std::optional<std::string> line_problem(const PointPx& from, const PointPx& to, int width_px, int height_px);
// A taught class: HSV within OpenCV's ranges (H 0-179, S and V 0-255, min <= max, a hue range may wrap),
// size_m and other_size_m 0.001 to 100 m, a name of letters, digits, '_' and '-'.
std::optional<std::string> class_setting_problem(const ClassSetting& setting);
// The class the config's class (or, when the config has none, the defaults) becomes with the taught keys.
ObjectClass apply_class_setting(const ClassSetting& setting, std::optional<ObjectClass> base);
// The taught keys of a class, as a setting (to tell whether a config's class was edited since).
bool same_taught_keys(const ObjectClass& a, const ObjectClass& b);

// Thread-safe: servers write, the processing thread reads once per frame. Reads of the current values
// (Modbus holding registers) see a write at once, before the frame loop has applied it.
class ControlState {
public:
    explicit ControlState(std::vector<ZoneSetting> zones, std::vector<LineSetting> lines = {})
        : zones_(std::move(zones)), lines_(std::move(lines)) {}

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
    // A zone's region (checked by region_problem where it arrives).
    void set_zone_region(size_t k, std::vector<PointPx> region_px, const std::string& origin) {
        std::lock_guard<std::mutex> lock(mutex_);
        if (k >= zones_.size()) return;
        zones_[k].region_px = std::move(region_px);
        zones_[k].origin = origin;
        ++version_;
        ++settings_changes_;
    }
    std::vector<LineSetting> lines() const {
        std::lock_guard<std::mutex> lock(mutex_);
        return lines_;
    }
    void set_line(size_t k, PointPx from, PointPx to, const std::string& origin) {
        std::lock_guard<std::mutex> lock(mutex_);
        if (k >= lines_.size()) return;
        lines_[k].from_px = from;
        lines_[k].to_px = to;
        lines_[k].origin = origin;
        ++version_;
        ++settings_changes_;
    }
    // The classes taught at run time, in the order taught (one per name).
    std::vector<ClassSetting> classes() const {
        std::lock_guard<std::mutex> lock(mutex_);
        return classes_;
    }
    void set_class(ClassSetting c) {
        std::lock_guard<std::mutex> lock(mutex_);
        bool found = false;
        for (auto& old : classes_)
            if (old.name == c.name) old = c, found = true;
        if (!found) classes_.push_back(std::move(c));
        ++version_;
        ++settings_changes_;
    }
    // Every zone and line back to these values (the config's), no taught class, as one change; not a write.
    void reset(const std::vector<ZoneSetting>& zones, const std::vector<LineSetting>& lines,
               const std::vector<ClassSetting>& classes = {}) {
        std::lock_guard<std::mutex> lock(mutex_);
        zones_ = zones;
        lines_ = lines;
        classes_ = classes;
        ++settings_changes_;
    }
    // Camera controls: a write asks, the capture thread applies them between frames and answers; the write
    // waits for the answer (the camera may refuse: no such control, out of its range).
    uint64_t request_camera(const CameraSetting& c) {
        std::lock_guard<std::mutex> lock(mutex_);
        // Requests not taken yet are merged: each waiting write gets the one answer of the merged request.
        if (camera_request_) {
            if (c.exposure_us) camera_request_->exposure_us = c.exposure_us;
            if (c.gain) camera_request_->gain = c.gain;
            camera_request_->origin = c.origin;
        } else {
            camera_request_ = c;
        }
        return ++camera_ticket_;
    }
    // The capture thread's side: the newest request not answered yet.
    bool take_camera_request(CameraSetting& c, uint64_t& ticket) {
        std::lock_guard<std::mutex> lock(mutex_);
        if (!camera_request_) return false;
        c = *camera_request_;
        camera_request_.reset();
        ticket = camera_ticket_;
        return true;
    }
    void answer_camera(uint64_t ticket, std::optional<std::string> error, const CameraSetting& asked) {
        {
            std::lock_guard<std::mutex> lock(mutex_);
            camera_answered_ = std::max(camera_answered_, ticket);  // it answers every ticket merged into it
            camera_error_ = error;
            if (!error) {
                if (asked.exposure_us) camera_.exposure_us = asked.exposure_us;
                if (asked.gain) camera_.gain = asked.gain;
                camera_.origin = asked.origin;
                camera_.time_utc.clear();
                ++version_;
                ++settings_changes_;
            }
        }
        camera_cv_.notify_all();
    }
    // The answer to `ticket`: nullopt when none came within `timeout`; else the camera's refusal, or none.
    std::optional<std::optional<std::string>> wait_camera_answer(uint64_t ticket, std::chrono::milliseconds timeout) {
        std::unique_lock<std::mutex> lock(mutex_);
        if (!camera_cv_.wait_for(lock, timeout, [&] { return camera_answered_ >= ticket; })) return std::nullopt;
        // A later request merged with this one may have been answered since: its answer is this one's too.
        return camera_error_;
    }
    CameraSetting camera() const {
        std::lock_guard<std::mutex> lock(mutex_);
        return camera_;
    }
    // The camera's setting restored at start (already applied), or cleared with the overrides.
    void reset_camera(const CameraSetting& c) {
        std::lock_guard<std::mutex> lock(mutex_);
        camera_ = c;
        ++settings_changes_;
    }
    void reset_classes(const std::vector<ClassSetting>& classes) {
        std::lock_guard<std::mutex> lock(mutex_);
        classes_ = classes;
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
    std::vector<LineSetting> lines_;
    std::vector<ClassSetting> classes_;
    CameraSetting camera_;
    std::optional<CameraSetting> camera_request_;
    uint64_t camera_ticket_ = 0;
    uint64_t camera_answered_ = 0;
    std::optional<std::string> camera_error_;
    std::condition_variable camera_cv_;
    uint64_t version_ = 0;
    uint64_t settings_changes_ = 0;
    std::vector<int> count_resets_;
    bool latch_reset_ = false;
    std::string clear_overrides_;
};

}  // namespace ranged
