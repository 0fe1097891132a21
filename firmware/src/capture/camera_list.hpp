// What cameras this board has, with the names a config should use: `ranged --list-cameras [--json]`
// (and `rangecfg cameras`, which shows it as a table). As rpicam-apps' --list-cameras does, it asks the
// same libraries the sources open cameras with, so what is listed is what a source URI can open.
#pragma once

#include <string>

#include <nlohmann/json.hpp>

namespace ranged {

// {"v4l2": [...], "libcamera": {"available": bool, "cameras": [...], "note": "..."}}. Never throws for a
// device that cannot be opened or queried: it is listed with an "error" naming why.
nlohmann::ordered_json list_cameras();

// The libcamera half (capture/camera_list_libcamera.cpp where libcamera is built in).
nlohmann::ordered_json list_libcamera_cameras();

// The same as lines for a person: one block per camera, the URI to put in the config first.
std::string format_camera_list(const nlohmann::ordered_json& list);

}  // namespace ranged
