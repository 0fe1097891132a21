#include "io/http_writes.hpp"

#include <algorithm>
#include <cmath>
#include <initializer_list>

#include <nlohmann/json.hpp>

namespace ranged {

namespace {

using nlohmann::ordered_json;

WriteRefusal bad(std::string message) { return {400, std::move(message)}; }

// One point [x, y] in pixels of the full image.
std::optional<std::string> read_point(const ordered_json& j, PointPx& out) {
    if (!j.is_array() || j.size() != 2 || !j[0].is_number() || !j[1].is_number())
        return "expected a point [x, y] in pixels of the full image";
    out = {j[0].get<double>(), j[1].get<double>()};
    return std::nullopt;
}

// Keys of a write body the handler does not know are refused by name, not ignored: a typo never "works".
std::optional<WriteRefusal> unknown_key(const ordered_json& body, std::initializer_list<const char*> known) {
    for (const auto& item : body.items()) {
        const std::string& key = item.key();
        if (std::none_of(known.begin(), known.end(), [&](const char* k) { return key == k; })) {
            std::string list;
            for (const char* k : known) list += (list.empty() ? "" : ", ") + std::string(k);
            return bad(key + ": not a key of this write (expected " + list + ")");
        }
    }
    return std::nullopt;
}

// The body as a JSON object, or the refusal with an example of a good one.
std::optional<WriteRefusal> object_body(const std::string& text, const char* example, ordered_json& body) {
    body = ordered_json::parse(text, nullptr, false);
    if (body.is_discarded() || !body.is_object()) return bad(std::string("the body must be a JSON object, e.g. ") + example);
    return std::nullopt;
}

std::optional<WriteRefusal> number(const ordered_json& body, const char* key, const char* expected,
                                   std::optional<double>& out) {
    if (!body.contains(key)) return std::nullopt;
    if (!body[key].is_number()) return bad(std::string(key) + ": expected " + expected);
    out = body[key].get<double>();
    return std::nullopt;
}

std::optional<WriteRefusal> need_image(cv::Size image, const char* what) {
    if (image.empty()) return WriteRefusal{409, std::string(what) + "no frame yet, so the image size is not known"};
    return std::nullopt;
}

}  // namespace

std::optional<WriteRefusal> read_zone_write(const std::string& text, const ZoneSetting& now, cv::Size image,
                                            ZoneWrite& out) {
    ordered_json body;
    if (auto r = object_body(text, "{\"distance_m\": 0.8}", body)) return r;
    if (auto r = unknown_key(body, {"distance_m", "hysteresis_m", "region_px"})) return r;
    if (auto r = number(body, "distance_m", "a number in metres", out.distance_m)) return r;
    if (auto r = number(body, "hysteresis_m", "a number in metres", out.hysteresis_m)) return r;
    if (body.contains("region_px")) {
        const auto& j = body["region_px"];
        if (!j.is_array() || j.size() > kRegionMaxPoints)
            return bad("region_px: expected a list of 3 to " + std::to_string(kRegionMaxPoints) + " points [x, y]");
        std::vector<PointPx> region;
        for (size_t i = 0; i < j.size(); ++i) {
            PointPx p;
            if (auto why = read_point(j[i], p)) return bad("region_px[" + std::to_string(i) + "]: " + *why);
            region.push_back(p);
        }
        if (auto r = need_image(image, "region_px: ")) return r;
        if (auto why = region_problem(region, image.width, image.height)) return bad("region_px: " + *why);
        out.region_px = std::move(region);
    }
    if (!out.distance_m && !out.hysteresis_m && !out.region_px)
        return bad("expected distance_m, hysteresis_m and/or region_px");
    ZoneSetting next = now;
    if (out.distance_m) next.distance_m = *out.distance_m;
    if (out.hysteresis_m) next.hysteresis_m = *out.hysteresis_m;
    if (const auto why = zone_setting_problem(next)) return bad(*why);
    return std::nullopt;
}

std::optional<WriteRefusal> read_line_write(const std::string& text, cv::Size image, LineWrite& out) {
    ordered_json body;
    if (auto r = object_body(text, "{\"from_px\": [0, 240], \"to_px\": [640, 240]}", body)) return r;
    if (auto r = unknown_key(body, {"from_px", "to_px"})) return r;
    for (const char* key : {"from_px", "to_px"}) {
        if (!body.contains(key)) return bad(std::string(key) + ": missing; a line needs both ends");
        if (auto why = read_point(body[key], std::string(key) == "from_px" ? out.from_px : out.to_px))
            return bad(std::string(key) + ": " + *why);
    }
    if (auto r = need_image(image, "")) return r;
    if (auto why = line_problem(out.from_px, out.to_px, image.width, image.height)) return bad(*why);
    return std::nullopt;
}

std::optional<WriteRefusal> read_proposal_request(const std::string& text, ProposalRequest& out) {
    ordered_json body;
    if (auto r = object_body(text, "{\"box\": [100, 80, 60, 40], \"size_m\": 0.2}", body)) return r;
    if (auto r = unknown_key(body, {"box", "size_m", "other_size_m", "name"})) return r;
    const auto& box = body.value("box", ordered_json());
    if (!box.is_array() || box.size() != 4 || !std::all_of(box.begin(), box.end(), [](const ordered_json& v) {
            return v.is_number() && std::isfinite(v.get<double>()) && std::abs(v.get<double>()) < 1e6;
        }))
        return bad("box: expected [x, y, width, height] in pixels of the full image");
    out.box = cv::Rect(static_cast<int>(box[0].get<double>()), static_cast<int>(box[1].get<double>()),
                       static_cast<int>(box[2].get<double>()), static_cast<int>(box[3].get<double>()));
    if (!body.contains("size_m") || !body["size_m"].is_number()) return bad("size_m: expected the object's size in metres");
    out.size_m = body["size_m"].get<double>();
    if (auto r = number(body, "other_size_m", "the object's other side in metres", out.other_size_m)) return r;
    if (body.contains("name")) {
        if (!body["name"].is_string()) return bad("name: expected a class name");
        out.name = body["name"].get<std::string>();
    }
    ClassSetting check;
    check.name = out.name;
    check.size_m = out.size_m;
    check.other_size_m = out.other_size_m;
    if (auto why = class_setting_problem(check)) return bad(*why);
    return std::nullopt;
}

std::optional<WriteRefusal> read_class_write(const std::string& text, const std::string& name, ClassSetting& out) {
    ordered_json body;
    if (auto r = object_body(text, "{\"hsv_min\": [170, 120, 50], \"hsv_max\": [10, 255, 255], \"size_m\": 0.2}", body))
        return r;
    if (auto r = unknown_key(body, {"name", "method", "hsv_min", "hsv_max", "size_m", "other_size_m", "shape"})) return r;
    out.name = name;
    if (body.contains("name") && body["name"] != name)
        return bad("name: the body says " + body["name"].dump() + ", the path " + name);
    if (body.contains("method") && body["method"] != "hsv") return bad("method: only a colour class (hsv) is taught from the page");
    for (const char* key : {"hsv_min", "hsv_max"}) {
        const auto& v = body.value(key, ordered_json());
        if (!v.is_array() || v.size() != 3 ||
            !std::all_of(v.begin(), v.end(), [](const ordered_json& x) { return x.is_number_integer(); }))
            return bad(std::string(key) + ": expected [h, s, v], whole numbers");
        auto& hsv = std::string(key) == "hsv_min" ? out.hsv_min : out.hsv_max;
        for (size_t i = 0; i < 3; ++i) {
            // Clamped one past the ranges, so that a huge number is refused as out of range, not wrapped.
            const auto n = v[i].is_number_unsigned() ? std::min<uint64_t>(v[i].get<uint64_t>(), 256)
                                                     : static_cast<uint64_t>(std::clamp<int64_t>(v[i].get<int64_t>(), -1, 256));
            hsv[i] = static_cast<int>(static_cast<int64_t>(n));
        }
    }
    if (!body.contains("size_m") || !body["size_m"].is_number()) return bad("size_m: expected the object's size in metres");
    out.size_m = body["size_m"].get<double>();
    if (auto r = number(body, "other_size_m", "metres", out.other_size_m)) return r;
    if (body.contains("shape")) {
        const std::string shape = body["shape"].is_string() ? body["shape"].get<std::string>() : "";
        const auto named = shape_named(shape);
        if (!named) return bad("shape: expected rectangle, ellipse or any");
        out.shape = *named;
    }
    if (auto why = class_setting_problem(out)) return bad(*why);
    return std::nullopt;
}

std::optional<WriteRefusal> read_camera_write(const std::string& text, CameraSetting& out) {
    ordered_json body;
    if (auto r = object_body(text, "{\"exposure_us\": 8000, \"gain\": 2}", body)) return r;
    if (auto r = unknown_key(body, {"exposure_us", "gain"})) return r;
    if (body.contains("exposure_us")) {
        if (!body["exposure_us"].is_number_integer()) return bad("exposure_us: expected a whole number of microseconds");
        const auto& v = body["exposure_us"];
        out.exposure_us = v.is_number_unsigned() ? static_cast<int>(std::min<uint64_t>(v.get<uint64_t>(), 100000000))
                                                 : static_cast<int>(std::clamp<int64_t>(v.get<int64_t>(), -1, 100000000));
    }
    std::optional<double> gain;
    if (auto r = number(body, "gain", "a number", gain)) return r;
    out.gain = gain;
    if (auto why = camera_setting_problem(out)) return bad(*why);
    return std::nullopt;
}

}  // namespace ranged
