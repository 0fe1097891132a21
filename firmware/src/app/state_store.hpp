// The [state] folder: counts and Modbus-written settings, written atomically so a power cut never
// leaves a half-written file (temporary file, fsync, rename, fsync of the folder).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "common/control.hpp"
#include "common/report.hpp"

namespace ranged {

// Everything changed at run time and kept over a restart (settings.json): zone thresholds and regions, line end
// points, classes taught from the web page.
struct Overrides {
    std::vector<ZoneSetting> zones;
    std::vector<LineSetting> lines;
    std::vector<ClassSetting> classes;
    std::optional<CameraSetting> camera;
    bool empty() const { return zones.empty() && lines.empty() && classes.empty() && !camera; }
};

class StateStore {
public:
    explicit StateStore(std::string folder) : folder_(std::move(folder)) {}
    bool enabled() const { return !folder_.empty(); }

    // Creates the folder if needed; false and the reason otherwise.
    bool prepare(std::string& error) const;

    // The saved counts; a file that is there but cannot be read, is damaged, or holds a count that is not a
    // whole number from 0 to 2^32 - 1 is refused whole (empty, `error` set). No file: empty, no error.
    std::vector<LineReport> load_counts(std::string& error) const;
    bool save_counts(const std::vector<LineReport>& counts, std::string& error) const;

    // Zone settings by name; entries for zones no longer in the config are ignored. A file that is there but
    // cannot be read, is damaged, or holds a value the write rules refuse is refused whole (empty, `error` set).
    std::vector<ZoneSetting> load_settings(std::string& error) const { return load_overrides(error).zones; }
    bool save_settings(const std::vector<ZoneSetting>& zones, std::string& error) const {
        return save_overrides({zones, {}, {}, std::nullopt}, error);
    }
    // The whole file: zones, lines and classes; refused whole as above (a region, line or class the write rules
    // refuse included).
    Overrides load_overrides(std::string& error) const;
    bool save_overrides(const Overrides& overrides, std::string& error) const;

    // The readers of the two files' text (`where` names the file in errors); the fuzzer calls them directly.
    static std::vector<LineReport> parse_counts(const std::string& text, const std::string& where, std::string& error);
    static std::vector<ZoneSetting> parse_settings(const std::string& text, const std::string& where, std::string& error) {
        return parse_overrides(text, where, error).zones;
    }
    static Overrides parse_overrides(const std::string& text, const std::string& where, std::string& error);
    static constexpr uintmax_t kMaxStateBytes = 1 << 20;

    // A refused file is renamed NAME.refused (kept for a person to look at, never overwritten by new state);
    // `kept` is where it went. False when it cannot be moved.
    bool keep_aside(const std::string& name, std::string& kept) const;

private:
    bool write_atomic(const std::string& name, const std::string& text, std::string& error) const;
    std::optional<std::string> read(const std::string& name, std::string& error) const;
    std::string folder_;
};

}  // namespace ranged
