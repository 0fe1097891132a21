// The box a user draws holds the object and some background. GrabCut (OpenCV's) separates the two by colour
// models of each; the object is then its outer outline (print and highlights inside filled, as the detector
// measures it), and its paint the pixels of the outline's dominant hue. The class's ranges are that paint's
// spread with margins for other light, narrowed while they would also take the object's surroundings; the
// proposal is then proved by detecting with it on the same image.
#include "vision/class_proposal.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <opencv2/imgproc.hpp>

#include "common/text.hpp"
#include "vision/mono_ranger.hpp"

namespace ranged {

namespace {

double share(const cv::Mat& taken, const cv::Mat& where) {
    const int n = cv::countNonZero(where);
    return n ? static_cast<double>(cv::countNonZero(taken & where)) / n : 0.0;
}

double percentile(std::vector<int> v, double p) {
    if (v.empty()) return 0;
    const auto k = static_cast<size_t>(std::clamp(p, 0.0, 1.0) * static_cast<double>(v.size() - 1));
    std::nth_element(v.begin(), v.begin() + static_cast<long>(k), v.end());
    return v[k];
}

double iou(const cv::Rect& a, const cv::Rect& b) {
    const double i = (a & b).area(), u = a.area() + b.area() - i;
    return u > 0 ? i / u : 0.0;
}

// Hue distance on OpenCV's 0-179 circle, signed: h - centre in [-90, 90).
int hue_offset(int h, int centre) { return ((h - centre + 270) % 180) - 90; }

}  // namespace

bool propose_class(const cv::Mat& bgr, const ProposalRequest& rq, ClassProposal& out, std::string& error) {
    const cv::Rect image(0, 0, bgr.cols, bgr.rows);
    const cv::Rect& box = rq.box;
    if (box.width < 8 || box.height < 8) {
        error = "--box: expected at least 8 x 8 pixels, found " + std::to_string(box.width) + " x " +
                std::to_string(box.height);
        return false;
    }
    if ((box & image) != box) {
        error = "--box: " + std::to_string(box.x) + "," + std::to_string(box.y) + "," + std::to_string(box.width) +
                "," + std::to_string(box.height) + " reaches outside the " + std::to_string(bgr.cols) + " x " +
                std::to_string(bgr.rows) + " image";
        return false;
    }
    if (box.area() > 0.8 * image.area()) {
        error = "--box: covers " + std::to_string(100 * box.area() / image.area()) +
                " % of the image; draw it around the object, with background around it";
        return false;
    }
    if (!(rq.size_m > 0) || (rq.other_size_m && !(*rq.other_size_m > 0))) {
        error = rq.size_m > 0 ? "--other-size-m: expected a positive size in metres" : "--size-m: expected a positive size in metres";
        return false;
    }

    // GrabCut on the box and half its size of surroundings, at most 400 px across (its cost grows with pixels).
    const int pad = std::max(box.width, box.height) / 2;
    const cv::Rect crop = cv::Rect(box.x - pad, box.y - pad, box.width + 2 * pad, box.height + 2 * pad) & image;
    const double scale = std::min(1.0, 400.0 / std::max(crop.width, crop.height));
    cv::Mat small;
    cv::resize(bgr(crop), small, cv::Size(), scale, scale, scale < 1 ? cv::INTER_AREA : cv::INTER_LINEAR);
    cv::Rect sbox(cvRound((box.x - crop.x) * scale), cvRound((box.y - crop.y) * scale), cvRound(box.width * scale),
                  cvRound(box.height * scale));
    sbox &= cv::Rect(1, 1, small.cols - 2, small.rows - 2);
    cv::Mat gc(small.size(), CV_8U, cv::Scalar(cv::GC_BGD)), bgd, fgd;
    try {
        cv::grabCut(small, gc, sbox, bgd, fgd, 4, cv::GC_INIT_WITH_RECT);
    } catch (const cv::Exception&) {
        error = "--box: leaves too little background around it to tell the object from it";
        return false;
    }
    cv::Mat fg_small = (gc == cv::GC_FGD) | (gc == cv::GC_PR_FGD), fg_crop;
    cv::resize(fg_small, fg_crop, crop.size(), 0, 0, cv::INTER_NEAREST);
    // The object: the largest outer outline, holes filled.
    std::vector<std::vector<cv::Point>> contours;
    cv::findContours(fg_crop, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
    if (contours.empty()) {
        error = "--box: no object found in it (GrabCut took all of it for background)";
        return false;
    }
    const auto biggest = std::max_element(contours.begin(), contours.end(), [](const auto& a, const auto& b) {
        return cv::contourArea(a) < cv::contourArea(b);
    });
    cv::Mat object = cv::Mat::zeros(bgr.size(), CV_8U);
    cv::drawContours(object(crop), contours, static_cast<int>(biggest - contours.begin()), 255, cv::FILLED);
    const int object_px = cv::countNonZero(object);
    out.object_fraction = static_cast<double>(object_px) / box.area();
    if (out.object_fraction < 0.05) {
        error = "--box: the object found in it fills only " + fixed(100 * out.object_fraction, 1) +
                " % of it; draw the box closely around the object";
        return false;
    }
    std::vector<cv::Point> outline = *biggest;
    for (auto& q : outline) q += crop.tl();
    out.outline_box = cv::boundingRect(outline);

    cv::Mat hsv;
    cv::cvtColor(bgr, hsv, cv::COLOR_BGR2HSV);
    // Paint: pixels with a hue to speak of (saturated, not dark) near the outline's dominant hue.
    std::vector<int> hist(180, 0);
    std::vector<cv::Vec3b> chroma;
    for (int y = out.outline_box.y; y < out.outline_box.br().y; ++y)
        for (int x = out.outline_box.x; x < out.outline_box.br().x; ++x) {
            if (!object.at<uchar>(y, x)) continue;
            const cv::Vec3b p = hsv.at<cv::Vec3b>(y, x);
            if (p[1] < 50 || p[2] < 40) continue;
            ++hist[p[0]];
            chroma.push_back(p);
        }
    int mode = 0;
    long best = -1;
    for (int h = 0; h < 180; ++h) {
        long s = 0;
        for (int k = -4; k <= 4; ++k) s += hist[static_cast<size_t>((h + k + 180) % 180)];
        if (s > best) best = s, mode = h;
    }
    std::vector<int> dh, sat, val;
    for (const auto& p : chroma) {
        const int d = hue_offset(p[0], mode);
        if (std::abs(d) > 25) continue;  // another hue: print, a logo, a reflection of something else
        dh.push_back(d);
        sat.push_back(p[1]);
        val.push_back(p[2]);
    }
    out.paint_fraction = static_cast<double>(dh.size()) / object_px;
    if (out.paint_fraction < 0.3) {
        error = "the object in --box is not coloured enough for a colour class: " + fixed(100 * out.paint_fraction, 0) +
                " % of it has one hue with saturation 50 or more (a grey, white or black object is found by its "
                "outline instead: method = \"edges\" with shape = \"rectangle\" or \"ellipse\" and other_size_m; or "
                "give it a coloured or printed marker)";
        return false;
    }

    // The ranges: the paint's 1st to 99th percentile of hue, widened 6 levels; saturation and value floors at
    // 0.6 and 0.25 of the paint's 3rd percentile, so that light four times dimmer, or a face turned from it,
    // still reads as the paint; the tops open. Narrowed, at most six times, while they take more than 1 % of
    // the object's surroundings.
    cv::Mat around = cv::Mat::zeros(bgr.size(), CV_8U);
    around(crop).setTo(255);
    cv::Mat grown;
    cv::dilate(object, grown, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(7, 7)));
    around.setTo(0, grown);
    ObjectClass& c = out.cls;
    c.name = rq.name;
    c.method = DetectMethod::Hsv;
    c.size_m = rq.size_m;
    c.other_size_m = rq.other_size_m;
    double tail = 0.01, margin_h = 6, s_frac = 0.6, v_frac = 0.25, floor_p = 0.03;
    for (int round = 0;; ++round) {
        const int h_lo = static_cast<int>(percentile(dh, tail) - margin_h);
        const int h_hi = static_cast<int>(percentile(dh, 1 - tail) + margin_h);
        const int s_min = std::clamp(static_cast<int>(percentile(sat, floor_p) * s_frac), 40, 250);
        const int v_min = std::clamp(static_cast<int>(percentile(val, floor_p) * v_frac), 25, 250);
        c.hsv_min = {(mode + h_lo + 180) % 180, s_min, v_min};
        c.hsv_max = {(mode + h_hi + 180) % 180, 255, 255};
        cv::Mat taken;
        hsv_range_mask(hsv, c.hsv_min, c.hsv_max, taken);
        out.surroundings_matched = share(taken, around);
        if (out.surroundings_matched <= 0.01 || round == 6) {
            out.paint_fraction = share(taken, object);
            break;
        }
        // Narrower: less of the paint's tails, floors nearer its own; at most a tenth of the paint given up.
        tail = std::min(0.05, tail + 0.01), margin_h = std::max(1.0, margin_h - 1);
        s_frac = std::min(1.0, s_frac + 0.1), v_frac = std::min(1.0, v_frac + 0.15), floor_p = std::min(0.1, floor_p + 0.015);
    }
    if (out.surroundings_matched > 0.01)
        out.notes.push_back("the colour ranges also take " + fixed(100 * out.surroundings_matched, 1) +
                            " % of the pixels around the object: something of its colour is near it");

    // Shape: how well the outline fills its turned rectangle, or an ellipse.
    const cv::RotatedRect rr = cv::minAreaRect(outline);
    const double area = cv::contourArea(outline);
    out.outline_fill = area / std::max(1.0, static_cast<double>(rr.size.area()));
    out.outline_aspect = std::max(rr.size.width, rr.size.height) / std::max(1.0f, std::min(rr.size.width, rr.size.height));
    double ellipse_fit = 0;
    if (outline.size() >= 5) {
        const cv::RotatedRect e = cv::fitEllipse(outline);
        ellipse_fit = area / std::max(1.0, CV_PI / 4 * static_cast<double>(e.size.width) * static_cast<double>(e.size.height));
    }
    out.outline_shape = out.outline_fill >= 0.9                                                       ? "rectangle"
                        : out.outline_fill > 0.7 && out.outline_fill < 0.86 && std::abs(ellipse_fit - 1) < 0.06 ? "ellipse"
                                                                                                  : "any";
    if (out.outline_shape != "any") {
        if (rq.other_size_m) {
            c.shape = out.outline_shape == "rectangle" ? ObjectShape::Rectangle : ObjectShape::Ellipse;
            const double want = std::max(rq.size_m, *rq.other_size_m) / std::min(rq.size_m, *rq.other_size_m);
            if (std::abs(out.outline_aspect / want - 1) > 0.25)
                out.notes.push_back("the outline's sides are " + fixed(out.outline_aspect, 2) + " to 1, the sizes given " +
                                    fixed(want, 2) + " to 1: is the object turned away from the camera?");
        } else {
            out.notes.push_back("the outline is a" + std::string(out.outline_shape == "ellipse" ? "n " : " ") +
                                out.outline_shape + " (fills " + fixed(100 * out.outline_fill, 0) +
                                " % of its turned rectangle); with --other-size-m the class gets shape = \"" +
                                out.outline_shape + "\" and tells the object from blobs of its colour");
        }
    }

    // Proof: the class detects on the same image (any focal length: the extent in pixels does not depend on it).
    ObjectClass probe = c;
    probe.filter_frames = 1;
    MonoRanger ranger({probe});
    MonoCalibration cal;
    cal.camera_matrix = (cv::Mat_<double>(3, 3) << 1000, 0, (bgr.cols - 1) / 2.0, 0, 1000, (bgr.rows - 1) / 2.0, 0, 0, 1);
    cal.distortion_coefficients = cv::Mat::zeros(1, 5, CV_64F);
    cal.image_size = bgr.size();
    ranger.set_calibration(cal);
    for (const auto& o : ranger.process(bgr))
        out.detected.push_back({o.bbox, iou(o.bbox, out.outline_box), o.extent_px});
    std::sort(out.detected.begin(), out.detected.end(), [](const auto& a, const auto& b) { return a.iou > b.iou; });
    out.found = !out.detected.empty() && out.detected.front().iou >= 0.5;
    if (out.detected.size() > 1)
        out.notes.push_back("the class also finds " + std::to_string(out.detected.size() - 1) +
                            " other object(s) in the image; give it a region_px, or check the scene");
    return true;
}

std::string proposal_toml(const ClassProposal& p, const std::string& command_line) {
    const ObjectClass& c = p.cls;
    auto box = [](const cv::Rect& r) {
        return std::to_string(r.x) + "," + std::to_string(r.y) + " " + std::to_string(r.width) + "x" +
               std::to_string(r.height);
    };
    std::string s = "# " + command_line + "\n";
    s += "# object: " + box(p.outline_box) + " (" + fixed(100 * p.object_fraction, 0) + " % of the box), " +
         fixed(100 * p.paint_fraction, 0) + " % of it in the ranges below\n";
    s += "# surroundings in the ranges: " + fixed(100 * p.surroundings_matched, 2) + " %\n";
    s += "# outline: " + p.outline_shape + " (fills " + fixed(100 * p.outline_fill, 0) + " % of its turned rectangle, sides " +
         fixed(p.outline_aspect, 2) + " to 1)\n";
    if (p.detected.empty()) {
        s += "# detects: nothing with these ranges\n";
    } else {
        const auto& d = p.detected.front();
        s += "# detects: " + std::to_string(p.detected.size()) + " object(s); the best " + box(d.bbox) + ", IoU " +
             fixed(d.iou, 2) + " with the outline" + (d.extent_px ? ", " + fixed(*d.extent_px, 1) + " px across" : "") +
             "\n";
    }
    for (const auto& n : p.notes) s += "# note: " + n + "\n";
    auto triple = [](const std::array<int, 3>& v) {
        return "[" + std::to_string(v[0]) + ", " + std::to_string(v[1]) + ", " + std::to_string(v[2]) + "]";
    };
    s += "[[object]]\nname = \"" + c.name + "\"\nmethod = \"hsv\"\nhsv_min = " + triple(c.hsv_min) +
         "\nhsv_max = " + triple(c.hsv_max) + "\nsize_m = " + fixed(c.size_m, 4) + "\n";
    if (c.other_size_m) s += "other_size_m = " + fixed(*c.other_size_m, 4) + "\n";
    if (c.shape != ObjectShape::Any) s += std::string("shape = \"") + shape_name(c.shape) + "\"\n";
    return s;
}

}  // namespace ranged
