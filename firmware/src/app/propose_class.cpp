#include "app/propose_class.hpp"

#include <cstdio>
#include <filesystem>
#include <system_error>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "vision/class_proposal.hpp"

namespace ranged {

namespace {
nlohmann::ordered_json rect_json(const cv::Rect& r) { return {r.x, r.y, r.width, r.height}; }
}  // namespace

int run_propose_class(const Options& opt, int argc, char** argv) {
    const std::string& path = *opt.propose_image;
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) {
        std::fprintf(stderr, "ranged: --propose-class: %s: %s\n", path.c_str(),
                     std::filesystem::exists(path, ec) ? "not a regular file" : "no such file");
        return 2;
    }
    // Refuse images a board cannot hold before decoding them (a small PNG can declare a huge size).
    cv::Mat bgr;
    try {
        bgr = cv::imread(path, cv::IMREAD_COLOR);
    } catch (const cv::Exception& e) {
        std::fprintf(stderr, "ranged: --propose-class: %s: cannot be read as an image: %s\n", path.c_str(), e.what());
        return 2;
    }
    if (bgr.empty()) {
        std::fprintf(stderr, "ranged: --propose-class: %s: not an image OpenCV can read (PNG, JPEG, PPM, ...)\n",
                     path.c_str());
        return 2;
    }
    ProposalRequest rq;
    rq.box = cv::Rect((*opt.box)[0], (*opt.box)[1], (*opt.box)[2], (*opt.box)[3]);
    rq.size_m = *opt.size_m;
    rq.other_size_m = opt.other_size_m;
    if (opt.class_name) rq.name = *opt.class_name;
    ClassProposal p;
    std::string error;
    if (!propose_class(bgr, rq, p, error)) {
        std::fprintf(stderr, "ranged: %s: %s\n", path.c_str(), error.c_str());
        return 2;
    }
    if (opt.json) {
        nlohmann::ordered_json c = {{"name", p.cls.name}, {"method", "hsv"}, {"hsv_min", p.cls.hsv_min},
                                    {"hsv_max", p.cls.hsv_max}, {"size_m", p.cls.size_m}};
        if (p.cls.other_size_m) c["other_size_m"] = *p.cls.other_size_m;
        if (p.cls.shape != ObjectShape::Any) c["shape"] = shape_name(p.cls.shape);
        nlohmann::ordered_json det = nlohmann::ordered_json::array();
        for (const auto& d : p.detected) {
            nlohmann::ordered_json j = {{"bbox", rect_json(d.bbox)}, {"iou", d.iou}};
            j["extent_px"] = d.extent_px ? nlohmann::ordered_json(*d.extent_px) : nlohmann::ordered_json(nullptr);
            det.push_back(j);
        }
        const nlohmann::ordered_json j = {{"class", c},
                                          {"image", path},
                                          {"image_size", {bgr.cols, bgr.rows}},
                                          {"box", rect_json(rq.box)},
                                          {"outline_box", rect_json(p.outline_box)},
                                          {"object_fraction", p.object_fraction},
                                          {"paint_fraction", p.paint_fraction},
                                          {"surroundings_matched", p.surroundings_matched},
                                          {"outline", {{"shape", p.outline_shape}, {"fill", p.outline_fill},
                                                       {"aspect", p.outline_aspect}}},
                                          {"detected", det},
                                          {"found", p.found},
                                          {"notes", p.notes}};
        std::printf("%s\n", j.dump(2).c_str());
    } else {
        std::string cmd = "ranged";
        for (int i = 1; i < argc; ++i) cmd += std::string(" ") + argv[i];
        std::fputs(proposal_toml(p, cmd).c_str(), stdout);
    }
    if (!p.found) {
        std::fprintf(stderr, "ranged: %s: the proposed class does not find the object in the box again%s\n", path.c_str(),
                     p.detected.empty() ? "" : " (what it finds lies elsewhere)");
        return 1;
    }
    return 0;
}

}  // namespace ranged
