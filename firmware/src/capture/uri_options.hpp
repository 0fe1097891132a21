// Camera URIs share one shape, SCHEME:NAME[?key=value&...]. One parser splits them and checks each
// option, so every camera source words its errors the same way.
#pragma once

#include <functional>
#include <string>
#include <vector>

namespace ranged {

struct UriOption {
    std::string key;
    std::string expected;                            // what a good value is, for the error
    std::function<bool(const std::string&)> apply;   // false: the value is not what `expected` says
};

// An integer option in [lo, hi].
UriOption int_option(std::string key, int lo, int hi, std::string expected, std::function<void(int)> set);

// Splits `spec` (the part after "SCHEME:") into NAME (`head`) and its options, applying each. An unknown
// key or a bad value: false, and `error` names the URI, the option and what was expected.
bool parse_uri_options(const std::string& scheme, const std::string& spec, const std::vector<UriOption>& options,
                       std::string& head, std::string& error);

}  // namespace ranged
