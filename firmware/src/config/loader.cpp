// Reads ranged.toml against the embedded schema into typed structs, collecting every problem with its line.
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>
#include <toml++/toml.h>

#include "common/text.hpp"
#include "config/config.hpp"
#include "vision/marker_finder.hpp"
#include "net/endpoint.hpp"

namespace ranged {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

const json& schema() {
    static const json s = json::parse(config_schema_json());
    return s;
}

int line_of(const toml::node& n) { return static_cast<int>(n.source().begin.line); }

// Values are read after the check, also from a config the check refused (to report every problem at once):
// a value outside int's range (hsv_max = [10, 1e13, 255]) must convert without undefined behaviour. The
// fuzzer found this; the check has already named the key.
int to_int(double x) {
    if (!(x == x)) return 0;  // NaN
    return static_cast<int>(std::clamp(std::round(x), -2147483648.0, 2147483647.0));
}

class Checker {
public:
    Checker(std::string file, fs::path dir, std::map<std::string, int>& key_lines)
        : file_(std::move(file)), dir_(std::move(dir)), key_lines_(key_lines) {}

    void problem(int line, const std::string& key, const std::string& message) {
        problems_.push_back({file_, line, key, message});
    }
    void warning(int line, const std::string& key, const std::string& message) {
        problems_.push_back({file_, line, key, message, false, true});
    }
    std::vector<ConfigProblem>& problems() { return problems_; }
    const fs::path& dir() const { return dir_; }

    // "v4l2:, file: or sbs:" from the schema's list.
    static std::string schemes_hint(const json& schemes) {
        std::string out;
        for (size_t i = 0; i < schemes.size(); ++i)
            out += (i == 0 ? "" : i + 1 == schemes.size() ? " or " : ", ") + schemes[i].get<std::string>();
        return out;
    }

    // Checks one value against its schema entry; true when it may be used.
    bool check_value(const toml::node& v, const json& spec, const std::string& key) {
        const std::string type = spec.at("type");
        const int line = line_of(v);
        if (type == "string" || type == "path" || type == "endpoint" || type == "enum") {
            if (!v.is_string()) {
                problem(line, key, "expected a string" + enum_hint(spec));
                return false;
            }
            const std::string s = **v.as_string();
            if (type == "enum") {
                for (const auto& allowed : spec.at("values"))
                    if (allowed.get<std::string>() == s) return true;
                problem(line, key, "\"" + s + "\" is not one of" + enum_hint(spec));
                return false;
            }
            if (type == "endpoint") return check_endpoint(s, line, key);
            if ((type == "string" || type == "path") && s.empty()) {
                problem(line, key, "expected a non-empty string");
                return false;
            }
            // A source URI names its kind (the daemon refuses any other at start): "/dev/video0" is not one.
            if (spec.contains("schemes")) {
                bool known = false;
                for (const auto& scheme : spec.at("schemes"))
                    known = known || s.rfind(scheme.get<std::string>(), 0) == 0;
                if (!known) {
                    problem(line, key, "\"" + s + "\": expected a URI starting with " + schemes_hint(spec.at("schemes")));
                    return false;
                }
            }
            if (spec.value("identifier", false) && !is_identifier(s)) {
                problem(line, key, "\"" + s + "\" must be letters, digits, '_' or '-', starting with a letter");
                return false;
            }
            return true;
        }
        if (type == "integer") {
            if (!v.is_integer()) {
                problem(line, key, "expected an integer" + range_hint(spec));
                return false;
            }
            return check_number(static_cast<double>(**v.as_integer()), spec, line, key, true);
        }
        if (type == "number") {
            if (!v.is_number()) {
                problem(line, key, "expected a number" + range_hint(spec));
                return false;
            }
            return check_number(v.value<double>().value_or(0), spec, line, key, false);
        }
        if (type == "boolean") {
            if (!v.is_boolean()) {
                problem(line, key, "expected true or false");
                return false;
            }
            return true;
        }
        if (type == "int_array" || type == "number_array" || type == "string_array") {
            const auto* arr = v.as_array();
            if (!arr) {
                problem(line, key, "expected an array");
                return false;
            }
            if (spec.contains("length") && arr->size() != spec.at("length").get<size_t>()) {
                problem(line, key, "expected " + std::to_string(spec.at("length").get<int>()) + " items, found " +
                                       std::to_string(arr->size()));
                return false;
            }
            bool ok = true;
            for (size_t i = 0; i < arr->size(); ++i) {
                const auto& item = *arr->get(i);
                const std::string ik = key + "[" + std::to_string(i) + "]";
                if (type == "string_array") {
                    if (!item.is_string()) {
                        problem(line, ik, "expected a string");
                        ok = false;
                    }
                    continue;
                }
                const bool is_int = type == "int_array";
                if (is_int ? !item.is_integer() : !item.is_number()) {
                    problem(line, ik, is_int ? "expected an integer" : "expected a number");
                    ok = false;
                    continue;
                }
                const double x = item.value<double>().value_or(0);
                const double lo = item_bound(spec, "item_min", i, -1e300);
                const double hi = item_bound(spec, "item_max", i, 1e300);
                if (x < lo || x > hi) {
                    problem(line, ik, "expected " + fmt(lo) + " to " + fmt(hi) + ", found " + fmt(x));
                    ok = false;
                }
            }
            return ok;
        }
        if (type == "int_array_list") {
            const auto* arr = v.as_array();
            if (!arr) {
                problem(line, key, "expected an array of arrays");
                return false;
            }
            json inner = spec;
            inner["type"] = "int_array";
            bool ok = true;
            for (size_t i = 0; i < arr->size(); ++i)
                ok = check_value(*arr->get(i), inner, key + "[" + std::to_string(i) + "]") && ok;
            return ok;
        }
        if (type == "point_px") return check_point(v, key);
        if (type == "polygon_px") {
            const auto* arr = v.as_array();
            if (!arr || arr->size() < 3) {
                problem(line, key, "expected an array of at least 3 points [[x, y], ...]");
                return false;
            }
            bool ok = true;
            for (size_t i = 0; i < arr->size(); ++i)
                ok = check_point(*arr->get(i), key + "[" + std::to_string(i) + "]", line) && ok;
            return ok;
        }
        problem(line, key, "schema error: unknown type " + type);
        return false;
    }

    // Checks every key of a table: unknown keys, types, then required keys.
    void check_table(const toml::table& t, const json& table_spec, const std::string& prefix, int table_line) {
        const json& keys = table_spec.at("keys");
        for (auto&& [k, v] : t) {
            const std::string name(k.str());
            const std::string full = prefix + "." + name;
            key_lines_[full] = static_cast<int>(k.source().begin.line);
            if (!keys.contains(name)) {
                problem(static_cast<int>(k.source().begin.line), full, "unknown key" + suggestion(name, keys));
                continue;
            }
            check_value(v, keys.at(name), full);
        }
        for (auto it = keys.begin(); it != keys.end(); ++it) {
            if (it.value().value("required", false) && !t.contains(it.key()))
                problem(table_line, prefix + "." + it.key(), "required key is missing");
        }
    }

private:
    static std::string fmt(double x) {
        std::ostringstream os;
        os << x;
        return os.str();
    }
    static bool is_identifier(const std::string& s) {
        if (s.empty() || !std::isalpha(static_cast<unsigned char>(s[0]))) return false;
        return std::all_of(s.begin(), s.end(), [](char c) {
            return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-';
        });
    }
    static std::string enum_hint(const json& spec) {
        if (!spec.contains("values")) return "";
        std::string out;
        for (const auto& v : spec.at("values")) out += (out.empty() ? " " : ", ") + v.dump();
        return out;
    }
    static std::string range_hint(const json& spec) {
        if (spec.contains("values")) return " (one of" + enum_hint(spec) + ")";
        std::string lo = spec.contains("min") ? fmt(spec["min"].get<double>())
                                              : spec.contains("min_exclusive")
                                                    ? "above " + fmt(spec["min_exclusive"].get<double>())
                                                    : "";
        std::string hi = spec.contains("max") ? fmt(spec["max"].get<double>()) : "";
        if (lo.empty() && hi.empty()) return "";
        return " (" + (lo.empty() ? std::string("up") : lo) + " to " + (hi.empty() ? "any" : hi) + ")";
    }
    static double item_bound(const json& spec, const char* name, size_t i, double dflt) {
        if (!spec.contains(name)) return dflt;
        const json& b = spec.at(name);
        if (b.is_array()) return i < b.size() ? b.at(i).get<double>() : dflt;
        return b.get<double>();
    }
    bool check_number(double x, const json& spec, int line, const std::string& key, bool integer) {
        if (!std::isfinite(x)) {
            problem(line, key, "expected a finite number");
            return false;
        }
        if (spec.contains("values")) {
            for (const auto& a : spec.at("values"))
                if (a.get<double>() == x) return true;
            problem(line, key, fmt(x) + " is not one of" + enum_hint(spec));
            return false;
        }
        const bool low = (spec.contains("min") && x < spec["min"].get<double>()) ||
                         (spec.contains("min_exclusive") && x <= spec["min_exclusive"].get<double>());
        const bool high = spec.contains("max") && x > spec["max"].get<double>();
        if (low || high) {
            problem(line, key, "expected" + range_hint(spec) + ", found " + fmt(x));
            return false;
        }
        if (integer && spec.contains("multiple_of")) {
            const long m = spec["multiple_of"].get<long>();
            if (std::fmod(x, static_cast<double>(m)) != 0) {
                problem(line, key, "expected a multiple of " + std::to_string(m) + ", found " + fmt(x));
                return false;
            }
        }
        if (integer && spec.value("odd", false) && std::fmod(x, 2.0) == 0) {
            problem(line, key, "expected an odd number, found " + fmt(x));
            return false;
        }
        return true;
    }
    bool check_endpoint(const std::string& s, int line, const std::string& key) {
        // Resolved here, as the server will resolve it: an address that cannot be bound is found at check time.
        std::string error;
        const auto ep = parse_endpoint(s, error);
        if (ep) resolve_endpoint(*ep, error);
        if (!error.empty()) problem(line, key, error);
        return error.empty();
    }
    bool check_point(const toml::node& v, const std::string& key, int line = -1) {
        if (line < 0) line = line_of(v);
        const auto* arr = v.as_array();
        if (!arr || arr->size() != 2 || !arr->get(0)->is_number() || !arr->get(1)->is_number()) {
            problem(line, key, "expected a point [x, y] in pixels");
            return false;
        }
        const double x = arr->get(0)->value<double>().value_or(-1), y = arr->get(1)->value<double>().value_or(-1);
        const double pixel_max = schema().at("limits").at("pixel_max").get<double>();
        if (!std::isfinite(x) || !std::isfinite(y)) {
            problem(line, key, "pixel coordinates must be finite numbers");
            return false;
        }
        if (x < 0 || y < 0) {
            problem(line, key, "pixel coordinates must not be negative");
            return false;
        }
        if (x > pixel_max || y > pixel_max) {
            problem(line, key, "pixel coordinates must be at most " + fmt(pixel_max) + ", found [" + fmt(x) + ", " + fmt(y) + "]");
            return false;
        }
        return true;
    }
    static std::string suggestion(const std::string& name, const json& keys) {
        // A typo in a safety setting must be noticed: name the nearest known key. No key is longer than 64
        // characters, so a longer name is no typo of one (and the distance would cost its length squared).
        if (name.size() > 64) return "";
        std::string best;
        size_t best_d = 3;
        for (auto it = keys.begin(); it != keys.end(); ++it) {
            const std::string& k = it.key();
            std::vector<size_t> prev(k.size() + 1), cur(k.size() + 1);
            for (size_t j = 0; j <= k.size(); ++j) prev[j] = j;
            for (size_t i = 1; i <= name.size(); ++i) {
                cur[0] = i;
                for (size_t j = 1; j <= k.size(); ++j)
                    cur[j] = std::min({prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (name[i - 1] != k[j - 1])});
                std::swap(prev, cur);
            }
            if (prev[k.size()] < best_d) {
                best_d = prev[k.size()];
                best = k;
            }
        }
        return best.empty() ? "" : " (did you mean \"" + best + "\"?)";
    }

    std::string file_;
    fs::path dir_;
    std::vector<ConfigProblem> problems_;
    std::map<std::string, int>& key_lines_;
};

// Reads validated values, falling back to the schema's defaults.
class View {
public:
    View(const toml::table* t, const json& spec) : t_(t), keys_(spec.at("keys")) {}
    bool has(const char* k) const { return t_ && t_->contains(k); }
    const toml::node* node(const char* k) const { return t_ ? t_->get(k) : nullptr; }

    std::string str(const char* k) const {
        if (auto* n = node(k); n && n->is_string()) return **n->as_string();
        return keys_.at(k).contains("default") ? keys_.at(k)["default"].get<std::string>() : std::string();
    }
    double num(const char* k) const {
        if (auto* n = node(k); n && n->is_number()) return n->value<double>().value_or(0);
        return keys_.at(k).contains("default") ? keys_.at(k)["default"].get<double>() : 0.0;
    }
    int integer(const char* k) const { return to_int(num(k)); }
    bool boolean(const char* k) const {
        if (auto* n = node(k); n && n->is_boolean()) return **n->as_boolean();
        return keys_.at(k).value("default", false);
    }
    std::optional<double> opt_num(const char* k) const {
        if (auto* n = node(k); n && n->is_number()) return n->value<double>();
        return std::nullopt;
    }
    std::optional<int> opt_int(const char* k) const {
        if (auto v = opt_num(k)) return to_int(*v);
        return std::nullopt;
    }
    std::vector<double> nums(const char* k) const {
        std::vector<double> out;
        if (auto* n = node(k); n && n->is_array())
            for (auto&& item : *n->as_array()) out.push_back(item.value<double>().value_or(0));
        return out;
    }
    std::vector<std::string> strs(const char* k) const {
        std::vector<std::string> out;
        if (auto* n = node(k); n && n->is_array())
            for (auto&& item : *n->as_array())
                if (item.is_string()) out.push_back(**item.as_string());
        return out;
    }
    PointPx point(const char* k) const {
        auto v = nums(k);
        return v.size() == 2 ? PointPx{v[0], v[1]} : PointPx{};
    }
    std::vector<PointPx> polygon(const char* k) const {
        std::vector<PointPx> out;
        if (auto* n = node(k); n && n->is_array())
            for (auto&& p : *n->as_array())
                if (auto* a = p.as_array(); a && a->size() == 2)
                    out.push_back({a->get(0)->value<double>().value_or(0), a->get(1)->value<double>().value_or(0)});
        return out;
    }
    std::string path(const char* k, const fs::path& dir) const {
        if (!has(k)) return "";
        fs::path p(str(k));
        return (p.is_absolute() ? p : dir / p).lexically_normal().string();
    }
    int line(const char* k) const {
        auto* n = node(k);
        return n ? line_of(*n) : 0;
    }

private:
    const toml::table* t_;
    const json& keys_;
};

std::array<int, 3> to3(const std::vector<double>& v, std::array<int, 3> dflt) {
    if (v.size() != 3) return dflt;
    return {to_int(std::trunc(v[0])), to_int(std::trunc(v[1])), to_int(std::trunc(v[2]))};
}

// The schema's "rules": rules across keys kept as data (the schema's "rules_doc" says how they read);
// rangecfg's _apply_rules reads them the same way.
class Rules {
public:
    Rules(const toml::table& root, Checker& chk) : root_(root), chk_(chk), tables_(schema().at("tables")) {}

    void apply() {
        for (const json& rule : schema().value("rules", json::array())) apply(rule);
    }

private:
    struct Path {
        std::string table;
        bool each;  // x[]: the [[x]] table being checked
        std::string key;
    };
    Path split(const std::string& p) const {
        if (const auto b = p.find("[]"); b != std::string::npos)
            return {p.substr(0, b), true, b + 3 <= p.size() ? p.substr(b + 3) : ""};
        if (tables_.contains(p)) return {p, false, ""};
        const auto dot = p.rfind('.');
        return {p.substr(0, dot), false, p.substr(dot + 1)};
    }
    // The table a path is in: table i of an array (its first without []), else null.
    const toml::table* table(const Path& p, long i) const {
        const auto n = root_.at_path(p.table);
        if (const auto* arr = n.as_array()) {
            const size_t k = p.each ? static_cast<size_t>(i) : 0;
            return arr->is_array_of_tables() && k < arr->size() ? arr->get(k)->as_table() : nullptr;
        }
        return n.as_table();
    }
    size_t count(const std::string& name) const {
        const auto* arr = root_.get(name) ? root_.get(name)->as_array() : nullptr;
        return arr && arr->is_array_of_tables() ? arr->size() : 0;
    }
    static json to_json(const toml::node& n) {
        if (const auto* s = n.as_string()) return s->get();
        if (const auto* x = n.as_integer()) return x->get();
        if (const auto* x = n.as_floating_point()) return x->get();
        if (const auto* b = n.as_boolean()) return b->get();
        json out = json::array();
        if (const auto* a = n.as_array())
            for (auto&& item : *a) out.push_back(to_json(item));
        return n.is_array() ? out : json();
    }
    // A key's value if of its schema type and not "" (given), else null, or with dflt its default;
    // a table path: true when the table is there.
    json value(const std::string& path, long i, bool dflt = false) const {
        const Path p = split(path);
        const toml::table* t = table(p, i);
        if (p.key.empty()) return t ? json(true) : json();
        const json& spec = tables_.at(p.table).at("keys").at(p.key);
        const std::string type = spec.at("type");
        const json v = t && t->get(p.key) ? to_json(*t->get(p.key)) : json();
        const bool ok = (type == "integer" || type == "number")  ? v.is_number()
                        : type == "boolean"                      ? v.is_boolean()
                        : type == "string" || type == "path" || type == "endpoint" || type == "enum"
                            ? v.is_string() && !v.get<std::string>().empty()
                            : v.is_array();
        if (ok) return v;
        return dflt && spec.contains("default") ? spec.at("default") : json();
    }
    static std::string path_of(const json& c) { return c.is_string() ? c.get<std::string>() : c.begin().key(); }
    bool holds(const json& c, long i) const {
        return c.is_string() ? !value(c, i).is_null() : value(c.begin().key(), i, true) == c.begin().value();
    }
    std::string key(const std::string& path, long i) const {
        const Path p = split(path);
        std::string k = p.table;
        if (p.each) {
            const toml::table* t = table(p, i);
            const toml::node* n = t ? t->get("name") : nullptr;
            const bool named = n && n->is_string() && !n->as_string()->get().empty();
            k += "." + (named ? n->as_string()->get() : std::to_string(i));
        }
        return p.key.empty() ? k : k + "." + p.key;
    }
    int line(const std::string& path, long i) const {
        const Path p = split(path);
        const toml::table* t = table(p, i);
        if (!t) return 1;
        return !p.key.empty() && !value(path, i).is_null() ? line_of(*t->get(p.key)) : line_of(*t);
    }
    static json listed(const json& rule, const std::string& name) {
        if (!rule.contains(name)) return json::array();
        return rule.at(name).is_array() ? rule.at(name) : json::array({rule.at(name)});
    }
    void report(const json& rule, const std::string& at, long i, const std::string& v = "") {
        std::string msg = rule.at("message");
        if (const auto p = msg.find("{value}"); p != std::string::npos) msg.replace(p, 7, v);
        chk_.problem(line(rule.value("line", rule.value("at", at)), i), key(rule.value("key", rule.value("at", at)), i),
                     msg);
    }
    // The [[x]] tables a rule names as x[] ("" when none): it is checked for each of them.
    static std::string each_of(json rule) {
        rule.erase("to");
        rule.erase("message");
        const std::string s = rule.dump();
        const auto at = s.find("[]");
        if (at == std::string::npos) return "";
        const auto quote = s.rfind('"', at);
        return s.substr(quote + 1, at - quote - 1);
    }
    void apply(const json& rule) {
        const std::string each = each_of(rule);
        std::set<json> seen, targets;
        if (rule.contains("refers")) {
            const std::string to = rule.at("to");
            for (size_t j = 0; j < count(split(to).table); ++j) targets.insert(value(to, static_cast<long>(j)));
        }
        const long n = each.empty() ? 0 : static_cast<long>(count(each));
        for (long i = each.empty() ? -1 : 0; i < n; ++i) {
            bool ok = true;
            for (const json& c : listed(rule, "if")) ok = ok && holds(c, i);
            if (!ok) continue;
            const std::string kind = rule.contains("requires") ? "requires"
                                     : rule.contains("one_of") ? "one_of"
                                     : rule.contains("excludes") ? "excludes"
                                                                 : "";
            if (!kind.empty()) {
                const json items = listed(rule, kind);
                std::vector<std::string> hit;  // the items that do not hold (that hold, for excludes)
                for (const json& c : items)
                    if (holds(c, i) == (kind == "excludes")) hit.push_back(path_of(c));
                if (!hit.empty() && (kind != "one_of" || hit.size() == items.size())) report(rule, hit[0], i);
            } else if (rule.contains("not_above")) {
                const json& pair = rule.at("not_above");
                const json a = value(pair[0], i, true), b = value(pair[1], i, true);
                if (a.is_number() && b.is_number() && a.get<double>() > b.get<double>()) report(rule, pair[0], i);
            } else if (rule.contains("unique")) {
                const json v = value(rule.at("unique"), i);
                if (!v.is_null() && !seen.insert(v).second) report(rule, rule.at("unique"), i, v.get<std::string>());
            } else if (rule.contains("refers")) {
                const json v = value(rule.at("refers"), i);
                for (const json& x : v.is_array() ? v : json::array({v}))
                    if (x.is_string() && !targets.count(x)) report(rule, rule.at("refers"), i, x.get<std::string>());
            } else {
                chk_.problem(1, "(schema)", "schema error: unknown rule " + rule.dump());
            }
        }
    }

    const toml::table& root_;
    Checker& chk_;
    const json& tables_;
};

// The host name as a topic level: letters, digits, '_' and '-' kept, anything else '-'.
std::string default_sensor_id() {
    char name[256] = {};
    if (::gethostname(name, sizeof name - 1) != 0 || !name[0]) return "ranged";
    std::string id(name);
    if (const auto dot = id.find('.'); dot != std::string::npos) id.resize(dot);
    for (char& ch : id)
        if (!std::isalnum(static_cast<unsigned char>(ch)) && ch != '_' && ch != '-') ch = '-';
    return id;
}

// The rules across keys that need code; the rest are data in the schema (Rules).
void check_rules(const toml::table& root, Config& c, Checker& chk) {
    const auto* oarr = root.get("object") ? root.get("object")->as_array() : nullptr;
    for (size_t i = 0; i < c.objects.size(); ++i) {
        const auto& o = c.objects[i];
        const auto* t = oarr ? oarr->get(i)->as_table() : nullptr;
        if (!t) continue;
        const View v(t, schema()["tables"]["object"]);
        const std::string k = "object." + (o.name.empty() ? std::to_string(i) : o.name);
        if (o.method == DetectMethod::Marker) {
            if (!markers_available())
                chk.problem(v.line("method"), k + ".method",
                            "this build of ranged has no marker support (its OpenCV has no aruco module; on bookworm "
                            "install libopencv-contrib-dev and rebuild)");
            const MarkerDictionary* d = find_marker_dictionary(o.marker_dictionary);
            if (d && o.marker_id && *o.marker_id >= d->size)
                chk.problem(v.line("marker_id"), k + ".marker_id",
                            "expected 0 to " + std::to_string(d->size - 1) + " (dictionary " + d->name + " has " +
                                std::to_string(d->size) + " markers), found " + std::to_string(*o.marker_id));
        }
        if (o.method != DetectMethod::Hsv || !v.has("hsv_min") || !v.has("hsv_max")) continue;
        for (size_t r = 0; r < o.extra_ranges.size(); ++r) {
            const auto& x = o.extra_ranges[r];
            if (x[1] > x[4] || x[2] > x[5])
                chk.problem(v.line("hsv_ranges"), k + ".hsv_ranges[" + std::to_string(r) + "]",
                            "saturation or value range is inverted (min above max)");
        }
        if (o.hsv_min[1] > o.hsv_max[1])
            chk.problem(v.line("hsv_min"), k + ".hsv_min", "saturation range is inverted (min above max)");
        if (o.hsv_min[2] > o.hsv_max[2])
            chk.problem(v.line("hsv_min"), k + ".hsv_min", "value range is inverted (min above max)");
    }

    const auto* zarr = root.get("zone") ? root.get("zone")->as_array() : nullptr;
    std::map<int, std::string> gpio_users;
    auto claim = [&](int gpio, const std::string& user, int l) {
        auto [it, fresh] = gpio_users.emplace(gpio, user);
        if (!fresh) chk.problem(l, user, "gpio line " + std::to_string(gpio) + " is already used by " + it->second);
    };
    for (size_t i = 0; i < c.zones.size(); ++i) {
        const auto& z = c.zones[i];
        const auto* t = zarr ? zarr->get(i)->as_table() : nullptr;
        if (!t || !z.gpio_line) continue;
        const View v(t, schema()["tables"]["zone"]);
        const std::string k = "zone." + (z.name.empty() ? std::to_string(i) : z.name);
        claim(*z.gpio_line, k + ".gpio_line", v.line("gpio_line"));
    }
    // A warn zone at or inside a stop zone that watches the same things never warns first: allowed (a site may
    // want it), but said.
    auto same_region = [](const ZoneConfig& a, const ZoneConfig& b) {
        if (a.region_px.size() != b.region_px.size()) return false;
        for (size_t i = 0; i < a.region_px.size(); ++i)
            if (a.region_px[i].x != b.region_px[i].x || a.region_px[i].y != b.region_px[i].y) return false;
        return true;
    };
    auto share_objects = [](const ZoneConfig& a, const ZoneConfig& b) {
        if (a.objects.empty() || b.objects.empty()) return true;
        for (const auto& o : a.objects)
            if (std::find(b.objects.begin(), b.objects.end(), o) != b.objects.end()) return true;
        return false;
    };
    for (size_t i = 0; i < c.zones.size(); ++i) {
        const auto& w = c.zones[i];
        if (w.kind != ZoneKind::Warn) continue;
        for (const auto& s : c.zones) {
            if (s.kind != ZoneKind::Stop || s.source != w.source || !same_region(w, s) || !share_objects(w, s) ||
                w.distance_m > s.distance_m)
                continue;
            const auto* t = zarr ? zarr->get(i)->as_table() : nullptr;
            const int l = t ? View(t, schema()["tables"]["zone"]).line("distance_m") : 0;
            chk.warning(l, "zone." + w.name + ".distance_m",
                        "the warn zone (" + fixed(w.distance_m, 3) + " m) is not beyond stop zone \"" + s.name + "\" (" +
                            fixed(s.distance_m, 3) + " m): the stop alarm comes first and this zone never warns; set "
                            "distance_m above " + fixed(s.distance_m, 3));
            break;
        }
    }
    if (c.gpio) {
        const View v(root.at_path("outputs.gpio").as_table(), schema()["tables"]["outputs.gpio"]);
        if (c.gpio->fault_line) claim(*c.gpio->fault_line, "outputs.gpio.fault_line", v.line("fault_line"));
        if (c.gpio->heartbeat_line) claim(*c.gpio->heartbeat_line, "outputs.gpio.heartbeat_line", v.line("heartbeat_line"));
        if (c.gpio->reset_line) claim(*c.gpio->reset_line, "outputs.gpio.reset_line", v.line("reset_line"));
        if (c.gpio->count_reset_line)
            claim(*c.gpio->count_reset_line, "outputs.gpio.count_reset_line", v.line("count_reset_line"));
    }

    if (c.mqtt) {
        const View v(root.at_path("outputs.mqtt").as_table(), schema()["tables"]["outputs.mqtt"]);
        std::string error;
        // An unknown scheme is the schema's problem ("schemes"); the rest of the URL is checked here.
        const std::string& b = c.mqtt->broker;
        if ((b.rfind("mqtt://", 0) == 0 || b.rfind("mqtts://", 0) == 0) && !parse_broker_url(b, error))
            chk.problem(v.line("broker"), "outputs.mqtt.broker", error);
        if (b.rfind("mqtts://", 0) != 0)
            for (const char* k : {"ca_file", "cert_file", "key_file"})
                if (v.has(k))
                    chk.problem(v.line(k), std::string("outputs.mqtt.") + k,
                                "TLS files need an mqtts:// broker (the broker is " + c.mqtt->broker + ")");
    }

    const auto* larr = root.get("line") ? root.get("line")->as_array() : nullptr;
    for (size_t i = 0; i < c.lines.size(); ++i) {
        const auto& l = c.lines[i];
        if (l.from_px.x == l.to_px.x && l.from_px.y == l.to_px.y)
            chk.problem(larr ? line_of(*larr->get(i)) : 0, "line." + l.name + ".to_px", "a line needs two different points");
    }
}

LoadResult load_from(const std::string& text, const std::string& file) {
    LoadResult result;
    const fs::path abs = fs::absolute(fs::path(file)).lexically_normal();
    result.config.file = abs.string();
    Checker chk(file, abs.parent_path(), result.config.key_lines);

    toml::table root;
    try {
        root = toml::parse(text, file);
    } catch (const toml::parse_error& e) {
        chk.problem(static_cast<int>(e.source().begin.line), "(syntax)", std::string(e.description()));
        result.problems = std::move(chk.problems());
        return result;
    }

    const json& tables = schema().at("tables");
    // First pass: structure and values.
    for (auto&& [k, v] : root) {
        const std::string name(k.str());
        const int l = static_cast<int>(k.source().begin.line);
        if (name == "outputs") {
            if (!v.is_table()) {
                chk.problem(l, name, "expected a table [outputs.*]");
                continue;
            }
            for (auto&& [sk, sv] : *v.as_table()) {
                const std::string sub = "outputs." + std::string(sk.str());
                if (!tables.contains(sub)) {
                    std::vector<std::string> known;
                    for (auto it = tables.begin(); it != tables.end(); ++it)
                        if (it.key().rfind("outputs.", 0) == 0) known.push_back(it.key());
                    std::sort(known.begin(), known.end());
                    std::string list;
                    for (const auto& k2 : known) list += (list.empty() ? "" : ", ") + k2;
                    chk.problem(static_cast<int>(sk.source().begin.line), sub, "unknown table (known: " + list + ")");
                } else if (!sv.is_table()) {
                    chk.problem(static_cast<int>(sk.source().begin.line), sub, "expected a table [" + sub + "]");
                } else {
                    chk.check_table(*sv.as_table(), tables.at(sub), sub, line_of(sv));
                }
            }
            continue;
        }
        if (!tables.contains(name)) {
            chk.problem(l, name, "unknown table");
            continue;
        }
        const json& spec = tables.at(name);
        if (spec.at("kind") == "table") {
            if (!v.is_table()) {
                chk.problem(l, name, "expected a table [" + name + "]");
                continue;
            }
            chk.check_table(*v.as_table(), spec, name, line_of(v));
        } else {
            const auto* arr = v.as_array();
            if (!arr || !arr->is_array_of_tables()) {
                chk.problem(l, name, "expected one or more [[" + name + "]] tables");
                continue;
            }
            if (arr->size() > spec.value("max_items", 1000u)) {
                chk.problem(l, name, "at most " + std::to_string(spec.value("max_items", 1000)) + " [[" + name +
                                         "]] tables are allowed, found " + std::to_string(arr->size()));
            }
            for (size_t i = 0; i < arr->size(); ++i) {
                const auto& t = *arr->get(i)->as_table();
                std::string label = std::to_string(i);
                if (auto* n = t.get("name"); n && n->is_string()) label = **n->as_string();
                chk.check_table(t, spec, name + "." + label, line_of(*arr->get(i)));
            }
        }
    }

    // Second pass: typed structs (values were checked above; invalid ones fall back to defaults).
    Config& c = result.config;
    const fs::path& dir = chk.dir();
    auto table = [&](const char* path) -> const toml::table* {
        auto n = root.at_path(path);
        return n ? n.as_table() : nullptr;
    };
    if (const auto* t = table("camera")) {
        const View v(t, tables["camera"]);
        CameraConfig cam;
        cam.source = v.str("source");
        cam.calibration = v.path("calibration", dir);
        cam.focal_px = v.opt_num("focal_px");
        cam.fps = v.has("fps") ? v.num("fps") : 30.0;
        cam.max_image_px = v.integer("max_image_px");
        c.camera = cam;
    }
    if (const auto* t = table("stereo")) {
        const View v(t, tables["stereo"]);
        StereoConfig s;
        s.left = v.str("left");
        s.right = v.str("right");
        s.source = v.str("source");
        s.calibration = v.path("calibration", dir);
        s.fps = v.has("fps") ? v.num("fps") : 30.0;
        s.max_image_px = v.integer("max_image_px");
        s.matcher = v.str("matcher");
        s.num_disparities = v.integer("num_disparities");
        s.min_disparity = v.integer("min_disparity");
        s.block_size = v.integer("block_size");
        s.prefilter_type = v.str("prefilter_type");
        s.prefilter_size = v.integer("prefilter_size");
        s.prefilter_cap = v.integer("prefilter_cap");
        s.uniqueness_ratio = v.integer("uniqueness_ratio");
        s.texture_threshold = v.integer("texture_threshold");
        s.speckle_window_px = v.integer("speckle_window_px");
        s.speckle_range = v.integer("speckle_range");
        s.search = v.str("search");
        s.threads = v.integer("threads");
        c.stereo = s;
    }
    auto each = [&](const char* name, auto&& fn) {
        if (auto* n = root.get(name); n && n->is_array_of_tables())
            for (auto&& item : *n->as_array()) fn(View(item.as_table(), tables[name]));
    };
    each("object", [&](const View& v) {
        ObjectClass o;
        o.name = v.str("name");
        const std::string method = v.str("method");
        o.method = method_named(method).value_or(DetectMethod::Hsv);  // the schema has checked the name
        o.marker_dictionary = v.str("marker_dictionary");
        o.marker_id = v.opt_int("marker_id");
        o.hsv_min = to3(v.nums("hsv_min"), o.hsv_min);
        o.hsv_max = to3(v.nums("hsv_max"), o.hsv_max);
        if (auto* n = v.node("hsv_ranges"); n && n->is_array()) {
            for (auto&& item : *n->as_array()) {
                const auto* a = item.as_array();
                if (!a || a->size() != 6) continue;
                std::array<int, 6> r{};
                for (size_t i = 0; i < 6; ++i) r[i] = to_int(std::trunc(a->get(i)->value<double>().value_or(0)));
                o.extra_ranges.push_back(r);
            }
        }
        const std::string ch = v.str("channel");
        o.channel = ch == "blue" ? 0 : ch == "green" ? 1 : 2;
        o.size_m = v.num("size_m");
        const std::string dim = v.str("dimension");
        o.dimension = dim == "height" ? Dimension::Height : dim == "max" ? Dimension::Max : Dimension::Width;
        o.other_size_m = v.opt_num("other_size_m");
        o.max_distance_m = v.opt_num("max_distance_m");
        const std::string shape = v.str("shape");
        o.shape = shape_named(shape).value_or(ObjectShape::Any);
        o.region_px = v.polygon("region_px");
        o.min_area_px = v.integer("min_area_px");
        o.max_area_px = v.integer("max_area_px");
        o.max_count = v.integer("max_count");
        o.filter_frames = v.integer("filter_frames");
        c.objects.push_back(o);
    });
    each("zone", [&](const View& v) {
        ZoneConfig z;
        z.name = v.str("name");
        z.kind = v.str("kind") == "warn" ? ZoneKind::Warn : ZoneKind::Stop;
        z.distance_m = v.num("distance_m");
        z.hysteresis_m = v.num("hysteresis_m");
        z.on_delay_frames = v.integer("on_delay_frames");
        z.on_delay_ms = v.integer("on_delay_ms");
        z.hold_ms = v.integer("hold_ms");
        z.latch = v.boolean("latch");
        z.objects = v.strs("objects");
        z.source = v.str("source") == "stereo" ? ZoneSource::Stereo : ZoneSource::Objects;
        z.region_px = v.polygon("region_px");
        z.min_area_px = v.integer("min_area_px");
        z.gpio_line = v.opt_int("gpio_line");
        c.zones.push_back(z);
    });
    {
        const View v(table("faults"), tables["faults"]);
        c.faults.stale_ms = v.integer("stale_ms");
        c.faults.overrun_ms = v.opt_int("overrun_ms");
        c.faults.overrun_frames = v.integer("overrun_frames");
        c.faults.frozen_frames = v.integer("frozen_frames");
        c.faults.dark_level = v.integer("dark_level");
        c.faults.saturated_fraction = v.num("saturated_fraction");
    }
    {
        const View v(table("motion"), tables["motion"]);
        c.motion.enabled = v.boolean("enabled");
        c.motion.history = v.integer("history");
        c.motion.var_threshold = v.num("var_threshold");
        c.motion.learning_rate = v.num("learning_rate");
        c.motion.detect_shadows = v.boolean("detect_shadows");
        c.motion.scale = v.num("scale");
        c.motion.min_area_px = v.integer("min_area_px");
        c.motion.anchor_bottom = v.str("anchor") == "bottom";
        c.motion.confirm_frames = v.integer("confirm_frames");
        c.motion.max_missed_frames = v.integer("max_missed_frames");
    }
    each("line", [&](const View& v) {
        c.lines.push_back({v.str("name"), v.point("from_px"), v.point("to_px"), v.num("hysteresis_px")});
    });
    if (const auto* t = table("outputs.serial")) {
        const View v(t, tables["outputs.serial"]);
        SerialConfig s;
        s.device = v.str("device");
        s.baud = v.integer("baud");
        const std::string p = v.str("parity");
        s.parity = p == "even" ? 'E' : p == "odd" ? 'O' : 'N';
        s.stop_bits = v.integer("stop_bits");
        s.format = v.str("format");
        s.interval_ms = v.integer("interval_ms");
        s.queue_lines = v.integer("queue_lines");
        c.serial = s;
    }
    if (const auto* t = table("outputs.modbus")) {
        const View v(t, tables["outputs.modbus"]);
        ModbusConfig m;
        m.tcp = v.str("tcp");
        m.max_clients = v.integer("max_clients");
        m.idle_timeout_ms = v.integer("idle_timeout_ms");
        m.rtu = v.str("rtu");
        m.baud = v.integer("baud");
        const std::string p = v.str("parity");
        m.parity = p == "none" ? 'N' : p == "odd" ? 'O' : 'E';
        m.stop_bits = v.integer("stop_bits");
        m.rs485 = v.boolean("rs485");
        m.unit_id = v.integer("unit_id");
        m.write_enable = v.boolean("write_enable");
        c.modbus = m;
    }
    if (const auto* t = table("outputs.http")) {
        const View v(t, tables["outputs.http"]);
        HttpConfig h;
        h.listen = v.str("listen");
        h.write_enable = v.boolean("write_enable");
        h.token_file = v.path("token_file", dir);
        h.view_fps = v.num("view_fps");
        h.view_width_px = v.integer("view_width_px");
        c.http = h;
    }
    if (const auto* t = table("outputs.mqtt")) {
        const View v(t, tables["outputs.mqtt"]);
        MqttConfig m;
        m.broker = v.str("broker");
        std::string ignored;  // a bad URL is a problem of check_rules
        if (const auto url = parse_broker_url(m.broker, ignored)) {
            m.tls = url->tls;
            m.host = url->endpoint.host;
            m.port = url->endpoint.port;
        }
        m.sensor_id = v.str("sensor_id");
        if (m.sensor_id.empty()) m.sensor_id = default_sensor_id();
        m.client_id = v.str("client_id");
        if (m.client_id.empty()) m.client_id = m.sensor_id;
        m.username = v.str("username");
        m.password_file = v.has("password_file") ? v.path("password_file", dir) : std::string();
        m.ca_file = v.has("ca_file") ? v.path("ca_file", dir) : std::string();
        m.cert_file = v.has("cert_file") ? v.path("cert_file", dir) : std::string();
        m.key_file = v.has("key_file") ? v.path("key_file", dir) : std::string();
        m.keepalive_s = v.integer("keepalive_s");
        m.record_interval_s = v.num("record_interval_s");
        m.queue_messages = v.integer("queue_messages");
        m.write_enable = v.boolean("write_enable");
        m.required = v.boolean("required");
        m.discovery = v.boolean("discovery");
        m.discovery_prefix = v.str("discovery_prefix");
        c.mqtt = m;
    }
    if (const auto* t = table("outputs.gpio")) {
        const View v(t, tables["outputs.gpio"]);
        c.gpio = GpioConfig{v.str("chip"),          v.opt_int("fault_line"),       v.opt_int("heartbeat_line"),
                            v.boolean("active_low"), v.opt_int("reset_line"),      v.opt_int("count_reset_line"),
                            v.integer("debounce_ms")};
    }
    {
        // Rotation applies to --jsonl PATH too: the schema's defaults when there is no table.
        const auto* t = table("outputs.jsonl");
        const View v(t, tables["outputs.jsonl"]);
        if (t) c.jsonl_path = v.str("path");
        c.jsonl_max_size_mb = v.num("max_size_mb");
        c.jsonl_max_files = v.integer("max_files");
    }
    if (const auto* t = table("state")) {
        const View v(t, tables["state"]);
        c.state.path = v.path("path", dir);
        c.state.save_interval_s = v.num("save_interval_s");
    }

    Rules(root, chk).apply();
    check_rules(root, c, chk);
    result.problems = std::move(chk.problems());
    std::stable_sort(result.problems.begin(), result.problems.end(),
                     [](const ConfigProblem& a, const ConfigProblem& b) { return a.line < b.line; });
    return result;
}

}  // namespace

std::string ConfigProblem::format() const {
    // A key can be as long as the file (a careless paste): its start names it well enough.
    const std::string shown = key.size() > 80 ? key.substr(0, 60) + "... (" + std::to_string(key.size()) + " characters)" : key;
    return file + ":" + std::to_string(line) + ": " + shown + ": " + (warning ? "warning: " : "") + message;
}

namespace {

const char* file_kind(mode_t mode) {
    if (S_ISDIR(mode)) return "a folder";
    if (S_ISFIFO(mode)) return "a FIFO";
    if (S_ISCHR(mode)) return "a character device";
    if (S_ISBLK(mode)) return "a block device";
    if (S_ISSOCK(mode)) return "a socket";
    return "not a regular file";
}

}  // namespace

bool read_config_file(const std::string& path, std::string& text, std::string& error) {
    // Non-blocking: a FIFO with no writer must not hang the check or a reload; it is refused below.
    const int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
    if (fd < 0) {
        error = "cannot open the config file: " + std::string(std::strerror(errno));
        return false;
    }
    struct stat st {};
    const long limit = schema().at("limits").at("config_bytes").get<long>();
    bool ok = ::fstat(fd, &st) == 0;
    if (!ok) {
        error = "cannot open the config file: " + std::string(std::strerror(errno));
    } else if (!S_ISREG(st.st_mode)) {
        error = std::string("expected a regular file, found ") + file_kind(st.st_mode);
        ok = false;
    } else if (st.st_size > limit) {
        error = std::to_string(st.st_size) + " bytes; a config file is at most " + std::to_string(limit) + " bytes";
        ok = false;
    }
    text.clear();
    // Read at most one byte over the limit: a file that grows while it is read is refused too.
    char buf[8192];
    while (ok) {
        const ssize_t n = ::read(fd, buf, sizeof buf);
        if (n < 0 && errno == EINTR) continue;
        if (n < 0) {
            error = "cannot read the config file: " + std::string(std::strerror(errno));
            ok = false;
            break;
        }
        if (n == 0) break;
        text.append(buf, static_cast<size_t>(n));
        if (static_cast<long>(text.size()) > limit) {
            error = "over " + std::to_string(limit) + " bytes; a config file is at most " + std::to_string(limit) + " bytes";
            ok = false;
        }
    }
    ::close(fd);
    return ok;
}

LoadResult load_config(const std::string& path) {
    std::string text, error;
    if (!read_config_file(path, text, error)) {
        LoadResult r;
        r.problems.push_back({path, 0, "(file)", error});
        return r;
    }
    return load_from(text, path);
}

LoadResult load_config_text(const std::string& text, const std::string& name) { return load_from(text, name); }

std::string config_file_as_json(const std::string& path) {
    std::string text, error;
    if (!read_config_file(path, text, error)) return "{}";
    try {
        const toml::table parsed = toml::parse(text, path);
        std::ostringstream os;
        os << toml::json_formatter{parsed};
        return os.str();
    } catch (const toml::parse_error&) {
        return "{}";
    }
}

}  // namespace ranged
