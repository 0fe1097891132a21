// libcamera cameras (a Pi's CSI cameras; vimc in the test VM), as libcamera's own CameraManager sees them:
// the id a `libcamera:` URI takes, the model and location properties, and what a viewfinder stream offers.
#include "capture/camera_list.hpp"

#include <cstdlib>

#include <libcamera/libcamera.h>

namespace ranged {

nlohmann::ordered_json list_libcamera_cameras() {
    using namespace libcamera;
    nlohmann::ordered_json out{{"available", true}, {"cameras", nlohmann::ordered_json::array()}};
    // libcamera logs its start (version, IPA search) at INFO on stderr; a listing shows only its errors,
    // unless the user asked for more with LIBCAMERA_LOG_LEVELS.
    ::setenv("LIBCAMERA_LOG_LEVELS", "*:ERROR", 0);
    CameraManager manager;
    if (const int r = manager.start(); r != 0) {
        out["available"] = false;
        out["note"] = "the camera manager did not start (" + std::to_string(r) + ")";
        return out;
    }
    {
        // The cameras must be released before the manager stops.
        const auto cameras = manager.cameras();
        for (size_t k = 0; k < cameras.size(); ++k) {
            const auto& cam = cameras[k];
            nlohmann::ordered_json c{{"index", k}, {"id", cam->id()}, {"uri", "libcamera:" + cam->id()}};
            const ControlList& props = cam->properties();
            const auto model = props.get(properties::Model);
            c["model"] = model ? *model : std::string("unknown");
            if (const auto location = props.get(properties::Location)) {
                c["location"] = *location == properties::CameraLocationFront  ? "front"
                                : *location == properties::CameraLocationBack ? "back"
                                                                               : "external";
            }
            nlohmann::ordered_json offered = nlohmann::ordered_json::array();
            // What a viewfinder stream (the role the source asks for) offers; asking needs no acquire.
            if (auto config = cam->generateConfiguration({StreamRole::Viewfinder}); config && !config->empty()) {
                const StreamFormats& sf = config->at(0).formats();
                for (const PixelFormat& pf : sf.pixelformats()) {
                    nlohmann::ordered_json sizes = nlohmann::ordered_json::array();
                    for (const Size& s : sf.sizes(pf)) sizes.push_back({{"width", s.width}, {"height", s.height}});
                    offered.push_back({{"pixel_format", pf.toString()}, {"sizes", sizes}});
                }
            }
            c["formats"] = offered;
            // The URI with a size the source will be given: 640x480 as the source asks it (RGB888 first), made
            // valid by the camera itself (vimc gives 636x480: its scaler's step), so the URI opens as listed.
            if (auto config = cam->generateConfiguration({StreamRole::Viewfinder}); config && !config->empty()) {
                StreamConfiguration& sc = config->at(0);
                sc.pixelFormat = formats::RGB888;
                sc.size = Size(640, 480);
                if (config->validate() != CameraConfiguration::Invalid)
                    c["uri"] = "libcamera:" + cam->id() + "?width=" + std::to_string(sc.size.width) +
                               "&height=" + std::to_string(sc.size.height);
            }
            out["cameras"].push_back(c);
        }
    }
    manager.stop();
    return out;
}

}  // namespace ranged
