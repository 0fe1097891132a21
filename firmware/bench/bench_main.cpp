// ranged_bench: runs one pipeline over a recording and prints per-stage timings and per-frame results as JSON.
// tools/bench.py runs it for each pipeline (pinned to one core) and prints the tables beside their baselines.
#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/video/background_segm.hpp>

#include "app/frame_processor.hpp"
#include "app/state_store.hpp"
#include "capture/av_video.hpp"
#include "capture/source.hpp"
#include "common/stats.hpp"
#include "config/config.hpp"
#include "vision/calibration.hpp"
#include "vision/mono_ranger.hpp"
#include "vision/motion_counter.hpp"
#include "vision/paper_pipeline.hpp"
#include "vision/stereo_ranger.hpp"
#include <opencv2/imgproc.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>

using namespace ranged;
using Clock = std::chrono::steady_clock;

namespace {

// A whole-number option, or a message naming it: std::stoi would throw on "x" and accept "3x".
bool int_option(const std::string& flag, const std::string& text, int min_value, int& out) {
    int v = 0;
    const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
    if (ec != std::errc() || end != text.data() + text.size() || v < min_value) {
        std::fprintf(stderr, "ranged_bench: %s expects a whole number >= %d, got '%s'\n", flag.c_str(), min_value,
                     text.c_str());
        return false;
    }
    out = v;
    return true;
}

int usage() {
    std::fprintf(stderr,
                 "usage: ranged_bench --pipeline mono|paper|motion|mog2|stereo|bm|sgbm --source URI [-c CONFIG] [--calibration FILE]\n"
                 "                    [--warmup N] [--repeat N]\n"
                 "       ranged_bench --disparity LEFT RIGHT OUT.png [--matcher bm|sgbm] [--num-disparities N] [--block-size N]\n");
    return 2;
}

// The daemon's matcher (StereoRanger::make_matcher with the config defaults, as a [stereo] table
// that sets only these keys) on one rectified pair; OUT is a 16-bit PNG of disparity x 16, 0 = none.
int disparity_main(int argc, char** argv) {
    StereoConfig c;
    std::vector<std::string> files;
    for (int i = 2; i < argc; ++i) {
        const std::string a = argv[i];
        auto next = [&]() -> std::string { return i + 1 < argc ? argv[++i] : ""; };
        if (a == "--matcher") c.matcher = next();
        else if (a == "--num-disparities") { if (!int_option(a, next(), 16, c.num_disparities)) return 2; }
        else if (a == "--block-size") { if (!int_option(a, next(), 1, c.block_size)) return 2; }
        else files.push_back(a);
    }
    if (files.size() != 3) return usage();
    const cv::Mat l = cv::imread(files[0], cv::IMREAD_GRAYSCALE), r = cv::imread(files[1], cv::IMREAD_GRAYSCALE);
    if (l.empty() || r.empty() || l.size() != r.size()) {
        std::fprintf(stderr, "ranged_bench: cannot read the pair %s %s\n", files[0].c_str(), files[1].c_str());
        return 2;
    }
    cv::Mat disp16;
    StereoRanger::make_matcher(c)->compute(l, r, disp16);
    cv::Mat out;
    disp16.setTo(0, disp16 < 0);
    disp16.convertTo(out, CV_16U);
    return cv::imwrite(files[2], out) ? 0 : 1;
}

// The baseline: full frame, rectification included, as a straightforward implementation would do it. A
// function of its own so that tools/bench.py can count its instructions with callgrind (--toggle-collect).
__attribute__((noinline)) cv::Mat full_frame_disparity(const cv::Mat& left_bgr, const cv::Mat& right_bgr,
                                                       const cv::Mat& m1x, const cv::Mat& m1y, const cv::Mat& m2x,
                                                       const cv::Mat& m2y, cv::StereoMatcher& matcher) {
    cv::Mat lg, rg, lr, rr, d;
    cv::cvtColor(left_bgr, lg, cv::COLOR_BGR2GRAY);
    cv::cvtColor(right_bgr, rg, cv::COLOR_BGR2GRAY);
    cv::remap(lg, lr, m1x, m1y, cv::INTER_LINEAR);
    cv::remap(rg, rr, m2x, m2y, cv::INTER_LINEAR);
    matcher.compute(lr, rr, d);
    return d;
}

}  // namespace

int main(int argc, char** argv) {
    if (argc > 1 && std::string(argv[1]) == "--disparity") return disparity_main(argc, argv);
    std::string pipeline, uri, config_path, calib_path;
    int warmup = 5;
    // --repeat N runs the pipeline N times on each frame (the records and times are the last run's): two
    // runs that differ only in N differ only by pipeline work, which is how instruction counts per frame
    // are taken without decoding and start-up in them.
    int repeat = 1;
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        auto next = [&]() -> std::string { return i + 1 < argc ? argv[++i] : ""; };
        if (a == "--pipeline") pipeline = next();
        else if (a == "--source") uri = next();
        else if (a == "-c") config_path = next();
        else if (a == "--calibration") calib_path = next();
        else if (a == "--warmup") { if (!int_option(a, next(), 0, warmup)) return 2; }
        else if (a == "--repeat") { if (!int_option(a, next(), 1, repeat)) return 2; }
        else return usage();
    }
    if (pipeline.empty() || uri.empty()) return usage();
    cv::setNumThreads(1);  // one core: the number a Pi's single processing thread would see
    // Decoding on this thread alone: the instruction counts per frame subtract two runs that differ only in
    // --repeat, which cancels decoding only when its share on this thread is the same in both.
    AvVideo::set_decoder_threads(1);

    Config cfg;
    if (!config_path.empty()) {
        auto r = load_config(config_path);
        if (!r.ok()) {
            for (const auto& p : r.problems) std::fprintf(stderr, "%s\n", p.format().c_str());
            return 2;
        }
        cfg = r.config;
    }
    std::optional<MonoCalibration> cal;
    if (!calib_path.empty()) {
        MonoCalibration c;
        std::string err;
        if (!load_mono_calibration(calib_path, c, err)) {
            std::fprintf(stderr, "%s\n", err.c_str());
            return 2;
        }
        cal = c;
    }
    std::string err;
    auto src = make_source(uri, SourceOptions{}, err);
    if (!src || !src->open(err)) {
        std::fprintf(stderr, "%s\n", err.c_str());
        return 2;
    }

    std::optional<StereoRanger> stereo;
    cv::Mat m1x, m1y, m2x, m2y;
    if (cfg.stereo) {
        StereoCalibration sc;
        if (!load_stereo_calibration(cfg.stereo->calibration, sc, err)) {
            std::fprintf(stderr, "%s\n", err.c_str());
            return 2;
        }
        stereo.emplace(*cfg.stereo, sc, cfg.objects, cfg.zones);
        cv::initUndistortRectifyMap(sc.M1, sc.D1, sc.R1, sc.P1, sc.image_size, CV_32FC1, m1x, m1y);
        cv::initUndistortRectifyMap(sc.M2, sc.D2, sc.R2, sc.P2, sc.image_size, CV_32FC1, m2x, m2y);
    }
    StereoConfig full_cfg = cfg.stereo ? *cfg.stereo : StereoConfig{};
    StereoConfig sgbm_cfg = full_cfg;
    sgbm_cfg.matcher = "sgbm";
    sgbm_cfg.block_size = 3;  // OpenCV's stereo_match sample: SGBM with a 3x3 block
    auto bm_full = StereoRanger::make_matcher(full_cfg);
    auto sgbm_full = StereoRanger::make_matcher(sgbm_cfg);
    // mono, motion and stereo run the daemon's own frame processor (health, ranging, counting, zones), on the
    // config cut down to the pipeline's part; the baselines (paper, mog2, bm, sgbm) are plain OpenCV.
    Config view = cfg;
    if (pipeline == "mono" && !calib_path.empty() && view.camera) view.camera->calibration = calib_path;
    if (pipeline == "mono" || pipeline == "stereo") view.motion.enabled = false;
    if (pipeline == "motion") {
        view.objects.clear();
        view.zones.clear();
        view.motion.enabled = true;
        if (!view.camera && !view.stereo) view.camera = CameraConfig{};
    }
    std::vector<ZoneSetting> zone_settings;
    for (const auto& z : view.zones) zone_settings.push_back({z.name, z.distance_m, z.hysteresis_m});
    ControlState control(zone_settings);
    const StateStore no_state("");
    std::unique_ptr<FrameProcessor> processor;
    if (pipeline == "mono" || pipeline == "motion" || pipeline == "stereo") {
        if (pipeline == "stereo" && !cfg.stereo) return usage();
        if (pipeline != "stereo" && !view.camera) view.camera = CameraConfig{};
        processor = std::make_unique<FrameProcessor>(view, make_ranging(view), control, no_state, std::nullopt);
    }
    auto mog2 = cv::createBackgroundSubtractorMOG2(500, 16.0, true);
    const double focal = cal ? cal->fx() : 600.0;
    const double size_m = cfg.objects.empty() ? 0.2 : cfg.objects[0].size_m;

    std::map<std::string, std::vector<double>> stages;
    std::vector<double> total;
    nlohmann::json frames = nlohmann::json::array();
    cv::Size size;
    for (int64_t n = 0;; ++n) {
        Frame f;
        const ReadStatus st = src->read(f);
        if (st == ReadStatus::EndOfStream) break;
        if (st != ReadStatus::Ok) continue;
        size = f.image.size();
        auto t0 = Clock::now();
        nlohmann::json rec;
        rec["frame"] = f.index;
        std::map<std::string, double> ms;
        for (int rep = 0; rep < repeat; ++rep) {
            t0 = Clock::now();
            if (processor) {
                const Report r = processor->process(f, FrameContext{});
                for (const auto& s : r.stages) ms[s.name] = s.ms;
                rec["distance_m"] = r.objects.empty() || !r.objects[0].distance_m ? nlohmann::json(nullptr)
                                                                                  : nlohmann::json(*r.objects[0].distance_m);
                rec["objects"] = r.objects.size();
                if (pipeline == "motion") {
                    nlohmann::json c = nlohmann::json::array();
                    for (const auto& l : r.lines) c.push_back({{"name", l.name}, {"in", l.in}, {"out", l.out}});
                    rec["lines"] = c;
                }
                if (pipeline == "stereo") {
                    nlohmann::json zs = nlohmann::json::array();
                    for (const auto& z : r.zones) zs.push_back(z.distance_m ? nlohmann::json(*z.distance_m) : nlohmann::json(nullptr));
                    rec["zones_m"] = zs;
                }
            } else if (pipeline == "paper") {
                auto r = paper_mono_pipeline(f.image, focal, size_m);
                ms["paper"] = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
                rec["distance_m"] = r.distance_m ? nlohmann::json(*r.distance_m) : nlohmann::json(nullptr);
            } else if (pipeline == "bm" || pipeline == "sgbm") {
                if (!stereo || f.right.empty()) return usage();
                full_frame_disparity(f.image, f.right, m1x, m1y, m2x, m2y, *(pipeline == "bm" ? bm_full : sgbm_full));
                ms[pipeline] = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
            } else if (pipeline == "mog2") {
                cv::Mat fg;
                mog2->apply(f.image, fg);
                ms["mog2"] = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
            } else {
                return usage();
            }
        }
        const double t = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
        if (n >= warmup) {
            total.push_back(t);
            for (const auto& [k, v] : ms) stages[k].push_back(v);
        }
        frames.push_back(rec);
    }
    // VmHWM, not getrusage's ru_maxrss: Linux carries ru_maxrss across exec, so a child of a large
    // Python process would report the parent's peak.
    double hwm_mb = 0;
    if (FILE* st = std::fopen("/proc/self/status", "r")) {
        char line[256];
        while (std::fgets(line, sizeof line, st))
            if (std::sscanf(line, "VmHWM: %lf", &hwm_mb) == 1) break;
        std::fclose(st);
        hwm_mb /= 1024.0;
    }
    nlohmann::ordered_json out;
    out["pipeline"] = pipeline;
    out["width"] = size.width;
    out["height"] = size.height;
    out["frames_timed"] = total.size();
    out["median_ms"] = percentile(total, 0.5);
    out["p99_ms"] = percentile(total, 0.99);
    out["fps"] = total.empty() ? 0.0 : 1000.0 / percentile(total, 0.5);
    out["peak_rss_mb"] = hwm_mb;
    nlohmann::ordered_json st = nlohmann::ordered_json::object();
    for (const auto& [k, v] : stages) st[k] = {{"median_ms", percentile(v, 0.5)}, {"p99_ms", percentile(v, 0.99)}};
    out["stages"] = st;
    out["frames"] = frames;
    std::printf("%s\n", out.dump().c_str());
    return 0;
}
