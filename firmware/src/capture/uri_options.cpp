#include "capture/uri_options.hpp"

#include <sstream>

namespace ranged {

namespace {

bool parse_int(const std::string& s, int lo, int hi, int& out) {
    try {
        size_t used = 0;
        const long v = std::stol(s, &used);
        if (used != s.size() || v < lo || v > hi) return false;
        out = static_cast<int>(v);
        return true;
    } catch (...) {
        return false;
    }
}

}  // namespace

UriOption int_option(std::string key, int lo, int hi, std::string expected, std::function<void(int)> set) {
    return {std::move(key), std::move(expected), [lo, hi, set = std::move(set)](const std::string& value) {
                int n = 0;
                if (!parse_int(value, lo, hi, n)) return false;
                set(n);
                return true;
            }};
}

bool parse_uri_options(const std::string& scheme, const std::string& spec, const std::vector<UriOption>& options,
                       std::string& head, std::string& error) {
    const std::string uri = scheme + ":" + spec;
    const size_t q = spec.find('?');
    head = spec.substr(0, q);
    if (q == std::string::npos) return true;
    std::stringstream ss(spec.substr(q + 1));
    std::string item;
    while (std::getline(ss, item, '&')) {
        const size_t eq = item.find('=');
        const std::string key = item.substr(0, eq), value = eq == std::string::npos ? "" : item.substr(eq + 1);
        const UriOption* option = nullptr;
        for (const auto& o : options)
            if (o.key == key) option = &o;
        if (!option) {
            std::string keys;
            for (size_t i = 0; i < options.size(); ++i)
                keys += (i == 0 ? "" : i + 1 == options.size() ? " or " : ", ") + options[i].key;
            error = uri + ": unknown option \"" + key + "\"; expected " + keys;
            return false;
        }
        if (!option->apply(value)) {
            error = uri + ": option " + key + "=" + value + ": expected " + option->expected;
            return false;
        }
    }
    return true;
}

}  // namespace ranged
