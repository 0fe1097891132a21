// Chooses a source from its URI scheme: adding a camera type is one file and one line here.
#include "capture/file_source.hpp"
#include "capture/pair_source.hpp"
#include "capture/sbs_source.hpp"
#include "capture/source.hpp"
#include "capture/v4l2_source.hpp"
#ifdef RANGED_HAVE_LIBCAMERA
#include "capture/libcamera_source.hpp"
#endif

namespace ranged {

std::unique_ptr<FrameSource> make_source(const std::string& uri, const SourceOptions& options, std::string& error) {
    auto starts = [&](const char* p) { return uri.rfind(p, 0) == 0; };
    if (starts("file:"))
        return std::make_unique<FileSource>(uri.substr(5), options.default_fps, options.max_image_px, options.loop);
    if (starts("sbs:")) {
        auto inner = make_source(uri.substr(4), options, error);
        if (!inner) return nullptr;
        return std::make_unique<SideBySideSource>(std::move(inner));
    }
    if (starts("v4l2:")) {
        V4l2Options o;
        if (!parse_v4l2_uri(uri.substr(5), o, error)) return nullptr;
        return std::make_unique<V4l2Source>(std::move(o));
    }
    if (starts("libcamera:")) {
#ifdef RANGED_HAVE_LIBCAMERA
        LibcameraOptions o;
        if (!parse_libcamera_uri(uri.substr(10), o, error)) return nullptr;
        return std::make_unique<LibcameraSource>(std::move(o));
#else
        error = uri + ": this build has no libcamera (libcamera-dev was not found at build time)";
        return nullptr;
#endif
    }
    error = "\"" + uri + "\": unknown source; expected file:PATH, sbs:URI, v4l2:DEVICE or libcamera:INDEX";
    return nullptr;
}

std::unique_ptr<FrameSource> make_configured_source(const Config& config, const SourceOverrides& o, std::string& error) {
    const bool stereo = config.stereo.has_value();
    SourceOptions so;
    so.default_fps = stereo ? config.stereo->fps : config.camera->fps;
    so.max_image_px = stereo ? config.stereo->max_image_px : config.camera->max_image_px;
    so.loop = o.loop;
    if (stereo && o.source.empty() && (!o.left.empty() || config.stereo->source.empty())) {
        auto a = make_source(o.left.empty() ? config.stereo->left : o.left, so, error);
        auto b = a ? make_source(o.right.empty() ? config.stereo->right : o.right, so, error) : nullptr;
        if (!a || !b) return nullptr;
        return std::make_unique<PairSource>(std::move(a), std::move(b));
    }
    const std::string uri = !o.source.empty() ? o.source : stereo ? config.stereo->source : config.camera->source;
    auto source = make_source(uri, so, error);
    if (source && stereo && uri.rfind("sbs:", 0) != 0) {
        error = "stereo needs a side-by-side source (sbs:URI) or --left and --right, not " + uri;
        return nullptr;
    }
    return source;
}

}  // namespace ranged
