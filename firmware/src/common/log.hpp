// Logging to stderr (the journal under systemd), with a per-key rate limit for the frame path.
#pragma once

#include <string>

namespace ranged::log {

enum class Level { Debug, Info, Warn, Error };

void set_min_level(Level level);
void write(Level level, const std::string& message);

inline void info(const std::string& m) { write(Level::Info, m); }
inline void warn(const std::string& m) { write(Level::Warn, m); }
inline void error(const std::string& m) { write(Level::Error, m); }
inline void debug(const std::string& m) { write(Level::Debug, m); }

// Logs at most once per interval for one key; counts what it suppressed and says so next time.
void rate_limited(Level level, const std::string& key, const std::string& message,
                  double interval_s = 5.0);

}  // namespace ranged::log
