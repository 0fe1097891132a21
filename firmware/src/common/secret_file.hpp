// A secret kept in a file of its own (an MQTT password, the web page's access token): the file's content with
// surrounding white space stripped, so a trailing newline from `echo` is not part of it.
#pragma once

#include <fstream>
#include <optional>
#include <sstream>
#include <string>

namespace ranged {

// nullopt when the file cannot be read; the caller names the key and what the file is for.
inline std::optional<std::string> read_secret_file(const std::string& path) {
    std::ifstream f(path);
    if (!f) return std::nullopt;
    std::stringstream ss;
    ss << f.rdbuf();
    const std::string s = ss.str();
    const auto b = s.find_first_not_of(" \t\r\n");
    const auto e = s.find_last_not_of(" \t\r\n");
    return b == std::string::npos ? std::string() : s.substr(b, e - b + 1);
}

}  // namespace ranged
