// Logging to stderr with sd-daemon priority prefixes, so journald keeps the levels.
#include "common/log.hpp"

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <mutex>

namespace ranged::log {
namespace {
std::mutex g_mutex;
Level g_min = Level::Info;

struct Limit {
    std::chrono::steady_clock::time_point last{};
    unsigned suppressed = 0;
};
std::map<std::string, Limit> g_limits;

const bool g_journal = std::getenv("JOURNAL_STREAM") != nullptr;

// Under journald, <N> prefixes are sd-daemon(3) priorities: it strips them and keeps the level.
const char* priority(Level l) {
    if (!g_journal) return "";
    switch (l) {
        case Level::Debug: return "<7>";
        case Level::Info: return "<6>";
        case Level::Warn: return "<4>";
        case Level::Error: return "<3>";
    }
    return "";
}

const char* word(Level l) {
    switch (l) {
        case Level::Warn: return "warning: ";
        case Level::Error: return "error: ";
        default: return "";
    }
}
}  // namespace

void set_min_level(Level level) {
    std::lock_guard<std::mutex> lock(g_mutex);
    g_min = level;
}

void write(Level level, const std::string& message) {
    std::lock_guard<std::mutex> lock(g_mutex);
    if (level < g_min) return;
    std::fprintf(stderr, "%sranged: %s%s\n", priority(level), word(level), message.c_str());
    std::fflush(stderr);
}

void rate_limited(Level level, const std::string& key, const std::string& message, double interval_s) {
    const auto now = std::chrono::steady_clock::now();
    unsigned suppressed = 0;
    {
        std::lock_guard<std::mutex> lock(g_mutex);
        auto& lim = g_limits[key];
        if (lim.last.time_since_epoch().count() != 0 &&
            std::chrono::duration<double>(now - lim.last).count() < interval_s) {
            ++lim.suppressed;
            return;
        }
        suppressed = lim.suppressed;
        lim.suppressed = 0;
        lim.last = now;
    }
    if (suppressed > 0) {
        write(level, message + " (" + std::to_string(suppressed) + " similar messages suppressed)");
    } else {
        write(level, message);
    }
}

}  // namespace ranged::log
