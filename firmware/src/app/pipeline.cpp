// The frame loop: capture -> vision -> zones -> sinks, on one processing thread, timed on frame timestamps.
#include "app/pipeline.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <numeric>
#include <sstream>

#include "capture/capture_thread.hpp"
#include "capture/mailbox.hpp"
#include "capture/source.hpp"
#include "common/log.hpp"
#include "io/console_sink.hpp"
#include "io/gpio_sink.hpp"
#include "app/notify.hpp"
#include "app/state_store.hpp"
#include "common/control.hpp"
#include "io/jsonl_sink.hpp"
#include "io/modbus_sink.hpp"
#include "io/serial_sink.hpp"
#include "vision/calibration.hpp"
#include "vision/image_health.hpp"
#include "vision/mono_ranger.hpp"
#include "vision/motion_counter.hpp"
#include "vision/stereo_calibration.hpp"
#include "vision/stereo_ranger.hpp"
#include "capture/pair_source.hpp"
#include "zones/zone_logic.hpp"

namespace ranged {

namespace {

std::atomic<bool> g_stop{false};
std::atomic<bool> g_reload{false};

using Clock = std::chrono::steady_clock;

double ms_between(Clock::time_point a, Clock::time_point b) {
    return std::chrono::duration<double, std::milli>(b - a).count();
}

double percentile(std::vector<double> v, double p) {
    if (v.empty()) return 0;
    std::sort(v.begin(), v.end());
    const size_t i = std::min(v.size() - 1, static_cast<size_t>(std::ceil(p * static_cast<double>(v.size())) - 1));
    return v[i];
}

std::string fmt(double x, int digits = 2) {
    char b[32];
    std::snprintf(b, sizeof b, "%.*f", digits, x);
    return b;
}

// One log line per fault raised or cleared (the journal then tells a technician what happened and when).
void log_fault_changes(FaultBits& logged, FaultBits now, int64_t frame) {
    if (now == logged) return;
    for (const auto& info : kFaultTable) {
        const FaultBits b = fault_bit(info.fault);
        if ((now & b) && !(logged & b))
            log::warn("fault raised: " + std::string(info.code) + " (" + info.meaning + ") at frame " + std::to_string(frame));
        if (!(now & b) && (logged & b)) log::info("fault cleared: " + std::string(info.code) + " at frame " + std::to_string(frame));
    }
    logged = now;
}

}  // namespace

void request_stop() { g_stop = true; }
void request_reload() { g_reload = true; }

std::vector<ConfigProblem> check_referenced_files(const Config& c) {
    std::vector<ConfigProblem> out;
    if (c.camera && !c.camera->calibration.empty()) {
        MonoCalibration cal;
        std::string err;
        if (!load_mono_calibration(c.camera->calibration, cal, err)) out.push_back({c.file, c.line_of("camera.calibration"), "camera.calibration", err, true});
    }
    if (c.stereo && !c.stereo->calibration.empty()) {
        StereoCalibration sc;
        std::string err;
        if (!load_stereo_calibration(c.stereo->calibration, sc, err)) {
            out.push_back({c.file, c.line_of("stereo.calibration"), "stereo.calibration", err, true});
        } else {
            // Nothing nearer than f * B / (min_disparity + num_disparities) can be matched: such a zone
            // would never see what it guards.
            const double min_m = sc.focal_px() * std::abs(sc.baseline_m()) /
                                 std::max(1, c.stereo->min_disparity + c.stereo->num_disparities);
            for (const auto& z : c.zones) {
                if (z.source != ZoneSource::Stereo || z.distance_m >= min_m) continue;
                const std::string key = "zone." + z.name + ".distance_m";
                out.push_back({c.file, c.line_of(key), key,
                               fmt(z.distance_m, 3) + " m is nearer than the matcher's minimum range " + fmt(min_m, 3) +
                                   " m (f*B / (min_disparity + num_disparities)); raise num_disparities or the distance"});
            }
        }
    }
    if (!c.state.path.empty()) {
        std::error_code ec;
        if (std::filesystem::exists(c.state.path, ec) && !std::filesystem::is_directory(c.state.path, ec))
            out.push_back({c.file, c.line_of("state.path"), "state.path", c.state.path + ": exists and is not a folder"});
    }
    return out;
}

int run_daemon(const Config& config, const Options& opt, Carry& carry, Config& reloaded) {
    const bool stereo_mode = config.stereo.has_value();
    SourceOptions so;
    so.default_fps = stereo_mode ? config.stereo->fps : config.camera->fps;
    std::string error;
    std::unique_ptr<FrameSource> source;
    if (stereo_mode && opt.source.empty() && (!opt.left.empty() || config.stereo->source.empty())) {
        const std::string l = opt.left.empty() ? config.stereo->left : opt.left;
        const std::string r = opt.right.empty() ? config.stereo->right : opt.right;
        auto a = make_source(l, so, error);
        auto b = a ? make_source(r, so, error) : nullptr;
        if (a && b) source = std::make_unique<PairSource>(std::move(a), std::move(b));
    } else {
        const std::string uri = !opt.source.empty() ? opt.source : stereo_mode ? config.stereo->source : config.camera->source;
        source = make_source(uri, so, error);
        if (source && stereo_mode && uri.rfind("sbs:", 0) != 0) {
            log::error("stereo needs a side-by-side source (sbs:URI) or --left and --right, not " + uri);
            return 2;
        }
    }
    if (!source || !source->open(error)) {
        log::error(error);
        return 2;
    }

    // Calibration: a problem here is a fault (outputs off, no ranging), not a refusal to start,
    // so counting and the other outputs keep working while the technician fixes it.
    std::optional<MonoCalibration> calibration;
    std::optional<StereoRanger> stereo;
    std::string calibration_error;
    if (stereo_mode) {
        StereoCalibration sc;
        if (load_stereo_calibration(config.stereo->calibration, sc, calibration_error)) {
            stereo.emplace(*config.stereo, sc, config.objects, config.zones);
            log::info("stereo: " + sc.file + " (rms " + fmt(sc.rms_px, 3) + " px), f " + fmt(sc.focal_px(), 1) +
                      " px, baseline " + fmt(1000 * std::abs(sc.baseline_m()), 1) + " mm, minimum range " +
                      fmt(stereo->min_range_m(), 3) + " m");
        } else {
            log::error(calibration_error + " (fault no_calibration: no stereo ranging)");
        }
    } else if (!config.camera->calibration.empty()) {
        MonoCalibration cal;
        if (load_mono_calibration(config.camera->calibration, cal, calibration_error)) {
            calibration = cal;
        } else {
            log::error(calibration_error + " (fault no_calibration: no ranging)");
        }
    }
    bool needs_ranging = !config.objects.empty();
    for (const auto& z : config.zones) needs_ranging = needs_ranging || z.source == ZoneSource::Stereo;
    MonoRanger ranger(config.objects);
    std::optional<MotionCounter> motion;
    if (config.motion.enabled) motion.emplace(config.lines, config.motion);
    std::vector<ZoneLogic> zones;
    for (const auto& z : config.zones) zones.emplace_back(z);
    ImageHealth health(config.faults);

    // Settings written over Modbus persist in the state folder and apply over the config at start.
    std::vector<ZoneSetting> zone_settings;
    for (const auto& z : config.zones) zone_settings.push_back({z.name, z.distance_m, z.hysteresis_m});
    StateStore store(config.state.path);
    if (store.enabled()) {
        std::string err;
        if (!store.prepare(err)) {
            log::error(err);
            return 2;
        }
        for (const auto& saved : store.load_settings(err)) {
            for (size_t k = 0; k < zone_settings.size(); ++k) {
                if (zone_settings[k].name != saved.name) continue;
                zone_settings[k] = saved;
                zones[k].set_thresholds(saved.distance_m, saved.hysteresis_m);
                log::info("zone " + saved.name + ": distance_m " + fmt(saved.distance_m, 3) + ", hysteresis_m " +
                          fmt(saved.hysteresis_m, 3) + " (written over Modbus, from " + config.state.path + ")");
            }
        }
        if (!err.empty()) log::warn(err);
        err.clear();
        const auto counts = store.load_counts(err);
        if (!err.empty()) log::warn(err);
        if (motion && !counts.empty()) {
            motion->set_counts(counts);
            log::info("counts restored from " + config.state.path + "/counts.json");
        }
    }
    if (motion && !carry.counts.empty() && !store.enabled()) motion->set_counts(carry.counts);
    ControlState control(zone_settings);
    uint64_t applied_version = control.version();

    const bool lossless = !source->live();
    std::vector<std::unique_ptr<Sink>> sinks;
    try {
        // GPIO first: the outputs follow the decision before any slower sink runs.
        if (config.gpio) {
            auto g = std::make_unique<GpioSink>(config, control);
            log::info("GPIO outputs on " + g->describe() + " (all de-energized until the first good frame)");
            sinks.push_back(std::move(g));
        }
        std::optional<std::string> jsonl = opt.jsonl ? opt.jsonl : config.jsonl_path;
        if (jsonl) sinks.push_back(std::make_unique<JsonlSink>(*jsonl, lossless));
        if (config.serial) sinks.push_back(std::make_unique<SerialSink>(*config.serial, lossless));
    } catch (const std::exception& e) {
        log::error(e.what());
        return 2;
    }
    if (opt.console) sinks.push_back(std::make_unique<ConsoleSink>());
    ModbusSink* modbus = nullptr;
    if (config.modbus) {
        std::vector<std::string> class_names;
        for (const auto& o : config.objects) class_names.push_back(o.name);
        try {
            auto m = std::make_unique<ModbusSink>(*config.modbus, control, class_names, config.zones.size(),
                                                  config.lines.size());
            modbus = m.get();
            log::info(m->describe() + " listening");
            sinks.push_back(std::move(m));
        } catch (const std::exception& e) {
            log::error(e.what());
            return 2;
        }
    }

    const double frame_period_ms = 1000.0 / source->fps();
    // The processing budget: a recording has no deadline unless one is configured.
    std::optional<double> budget_ms;
    if (config.faults.overrun_ms) budget_ms = *config.faults.overrun_ms;
    else if (source->live()) budget_ms = frame_period_ms;
    int overrun_run = 0;
    const int lag = ranger.filter_lag_frames();
    int confirm = 0;
    for (const auto& z : config.zones) confirm = std::max(confirm, z.on_delay_frames);
    // Worst case, DESIGN section 7: capture latency + confirmation frames x period + processing + output.
    const double response_ms = frame_period_ms /*capture*/ + (confirm + lag) * frame_period_ms + frame_period_ms;
    {
        std::ostringstream os;
        os << "ranged " << RANGED_VERSION << ": " << (stereo_mode ? "stereo" : "mono") << ", source " << source->describe() << ", "
           << (stereo_mode ? std::string(stereo ? "stereo calibration loaded" : "no stereo calibration")
               : calibration ? "calibration " + calibration->file + " (" + fmt(calibration->reprojection_error_px, 3) +
                                 " px" + (calibration->calibration_time.empty() ? "" : ", " + calibration->calibration_time) + ")"
               : config.camera && config.camera->focal_px ? "focal_px " + fmt(*config.camera->focal_px, 1)
                                         : std::string("no calibration"))
           << ", " << config.objects.size() << " object classes, " << config.zones.size() << " zones, "
           << config.lines.size() << " lines; worst-case response " << fmt(response_ms, 0) << " ms ("
           << confirm << " confirmation + " << lag << " filter frames at " << fmt(source->fps(), 1) << " fps); outputs ";
        std::string outputs;
        for (const auto& s : sinks) outputs += (outputs.empty() ? "" : ", ") + s->name();
        os << (outputs.empty() ? std::string("none") : outputs);
        log::info(os.str());
    }

    Mailbox<Frame> mailbox(lossless ? MailboxPolicy::Lossless : MailboxPolicy::Newest);
    CaptureThread capture(*source, mailbox, lossless && !opt.fast, opt.frames.value_or(0));
    // Outputs are requested de-energized and the servers listen: now systemd may consider us started.
    notify::ready();
    auto last_status = Clock::now();

    std::vector<double> proc_ms;
    std::map<std::string, std::vector<double>> stage_ms;
    uint64_t processed = 0, measured_frames = 0;
    bool calibration_checked = false;
    FaultBits logged_faults = 0;
    bool counts_dirty = false;
    double last_save_s = -1e9;
    std::vector<LineReport> last_counts;
    bool ever_good = false;
    Report last;
    const auto t_start = Clock::now();
    auto last_frame_at = t_start;
    // STATUS= for systemctl status, once a second, from frames and from idle reports alike (a lost camera
    // shows there too); fps over the last second, not since start.
    uint64_t status_processed = 0;
    auto post_status = [&](const Report& r) {
        const auto now = Clock::now();
        if (now - last_status < std::chrono::seconds(1)) return;
        const double secs = std::chrono::duration<double>(now - last_status).count();
        const double fps = static_cast<double>(processed - status_processed) / secs;
        last_status = now;
        status_processed = processed;
        std::string codes;
        for (const auto& f : fault_codes(r.faults)) codes += (codes.empty() ? "" : ",") + f;
        notify::status(fmt(fps, 1) + " fps, nearest " + (r.nearest_m ? fmt(*r.nearest_m, 3) + " m" : std::string("none")) +
                       ", faults " + (codes.empty() ? std::string("none") : codes));
    };
    int exit_code = 0;

    while (!g_stop) {
        notify::loop_alive();
        if (g_reload.exchange(false)) {
            // The new config must pass every check before the old one is given up.
            LoadResult next = load_config(config.file);
            if (next.ok())
                for (auto& p : check_referenced_files(next.config)) next.problems.push_back(p);
            if (!next.ok()) {
                log::error("SIGHUP: the new config is refused; the running one stays in force:");
                for (const auto& p : next.problems) log::error("  " + p.format());
            } else {
                log::info("SIGHUP: " + config.file + " is valid; restarting with it");
                reloaded = next.config;
                exit_code = kExitReload;
                break;
            }
        }
        Frame frame;
        // Wake at least every 100 ms, so a lost camera shows at once and not only after stale_ms.
        const auto poll_ms = std::chrono::milliseconds(std::min(config.faults.stale_ms, 100));
        const TakeStatus st = mailbox.take(frame, poll_ms);
        if (st == TakeStatus::Closed) break;
        if (st == TakeStatus::Timeout) {
            const bool stale = Clock::now() - last_frame_at >= std::chrono::milliseconds(config.faults.stale_ms);
            const bool lost = capture.stats().camera_lost;
            if (!stale && !lost) continue;
            // No frame for stale_ms, or the camera is gone: every output goes to its safe state until
            // frames return.
            Report idle = last;
            idle.has_frame = false;
            if (stale) idle.faults |= fault_bit(Fault::StaleFrames);
            if (lost) idle.faults |= fault_bit(Fault::CameraLost);
            for (auto& z : idle.zones) z.output_on = false;
            log_fault_changes(logged_faults, idle.faults, idle.frame);
            if (stale)
                log::rate_limited(log::Level::Warn, "stale", "no frame for " + std::to_string(config.faults.stale_ms) +
                                                                 " ms (fault stale_frames)");
            for (auto& s : sinks) s->publish_idle(idle);
            post_status(idle);
            continue;
        }
        const auto t0 = Clock::now();
        last_frame_at = t0;
        // Commands from outside (Modbus) take effect at a frame boundary, never in the middle of one.
        if (control.version() != applied_version) {
            applied_version = control.version();
            const auto now = control.zones();
            for (size_t k = 0; k < zones.size() && k < now.size(); ++k) {
                zones[k].set_thresholds(now[k].distance_m, now[k].hysteresis_m);
                log::info("zone " + now[k].name + ": distance_m " + fmt(now[k].distance_m, 3) + ", hysteresis_m " +
                          fmt(now[k].hysteresis_m, 3) + " (written over Modbus)");
            }
            std::string err;
            if (store.enabled() && !store.save_settings(now, err)) log::error("settings not saved: " + err);
        }
        for (int line : control.take_count_resets()) {
            if (motion) motion->reset(line);
            counts_dirty = true;
            log::info(line < 0 ? std::string("all counts reset") : "counts of line " + std::to_string(line) + " reset");
        }
        if (control.take_latch_reset())
            for (auto& z : zones) z.reset_latch();
        Report r;
        r.frame = frame.index;
        r.time_s = frame.time_s;

        if (!calibration_checked) {
            calibration_checked = true;
            const cv::Size size = frame.image.size();
            if (stereo) {
                const StereoCalibration& sc = stereo->calibration();
                if (sc.image_size != size || frame.right.size() != size) {
                    log::error("stereo.calibration: " + sc.file + ": calibrated for " +
                               std::to_string(sc.image_size.width) + "x" + std::to_string(sc.image_size.height) +
                               " but the cameras give " + std::to_string(size.width) + "x" +
                               std::to_string(size.height) + " (fault no_calibration)");
                    stereo.reset();
                }
            }
            if (!stereo_mode && !calibration && config.camera->focal_px)
                calibration = focal_only_calibration(*config.camera->focal_px, size);
            if (calibration && calibration->image_size != size) {
                log::error("camera.calibration: " + calibration->file + ": calibrated for " + std::to_string(calibration->image_size.width) + "x" +
                           std::to_string(calibration->image_size.height) + " but the camera gives " +
                           std::to_string(size.width) + "x" + std::to_string(size.height) + " (fault no_calibration)");
                calibration.reset();
            }
            ranger.set_calibration(calibration);
        }

        FaultBits faults = health.check(frame.image);
        const auto t1 = Clock::now();
        if (needs_ranging && (stereo_mode ? !stereo.has_value() : !calibration)) faults |= fault_bit(Fault::NoCalibration);
        if (frame.corrupt_before > 0) faults |= fault_bit(Fault::CorruptFrame);
        // Set from the frames before this one: their processing ran over the budget.
        if (overrun_run >= config.faults.overrun_frames) faults |= fault_bit(Fault::ProcessingOverrun);
        MonoTimings mt;
        std::vector<std::optional<double>> stereo_zone_m(config.zones.size());
        if (stereo_mode) {
            // The size was checked against the calibration on the first frame; one that changes later is
            // not a pair the maps fit.
            if (frame.right.empty() || frame.right.size() != frame.image.size() ||
                (stereo && frame.image.size() != stereo->calibration().image_size)) {
                faults |= fault_bit(Fault::CorruptFrame);
            } else if (stereo) {
                StereoResult sr = stereo->process(frame.image, frame.right);
                r.objects = std::move(sr.objects);
                stereo_zone_m = sr.zone_depth_m;
                if (sr.low_valid_disparity) faults |= fault_bit(Fault::LowValidDisparity);
                mt.detect_ms = sr.rectify_ms;
                mt.measure_ms = sr.match_ms + sr.measure_ms;
            }
        } else if (!config.objects.empty()) {
            r.objects = ranger.process(frame.image, &mt);
        }
        const auto t2 = Clock::now();
        if (motion) {
            r.lines = motion->process(frame.image);
            for (size_t k = 0; k < r.lines.size(); ++k)
                if (k >= last_counts.size() || r.lines[k].in != last_counts[k].in || r.lines[k].out != last_counts[k].out)
                    counts_dirty = true;
            last_counts = r.lines;
        } else {
            for (const auto& l : config.lines) r.lines.push_back({l.name, 0, 0});
        }
        // Counts are saved at most every save_interval_s of frame time, and on exit.
        if (store.enabled() && counts_dirty && r.time_s - last_save_s >= config.state.save_interval_s) {
            std::string err;
            if (!store.save_counts(r.lines, err)) log::rate_limited(log::Level::Error, "save", "counts not saved: " + err);
            counts_dirty = false;
            last_save_s = r.time_s;
        }
        const auto t3 = Clock::now();

        for (const auto& o : r.objects)
            if (o.distance_m && (!r.nearest_m || *o.distance_m < *r.nearest_m)) r.nearest_m = o.distance_m;
        for (const auto& d : stereo_zone_m)
            if (d && (!r.nearest_m || *d < *r.nearest_m)) r.nearest_m = d;
        for (auto& s : sinks)
            if (s->stats().failed) faults |= fault_bit(Fault::SinkFailed);
        r.faults = faults;
        log_fault_changes(logged_faults, faults, r.frame);
        if (faults == 0) ever_good = true;
        // Until the first good frame every output stays de-energized (start-up is not "all well").
        const bool ok = faults == 0 && ever_good;
        for (size_t k = 0; k < zones.size(); ++k) {
            auto& z = zones[k];
            const ZoneInput in = z.config().source == ZoneSource::Stereo ? ZoneInput{stereo_zone_m[k], false}
                                                                         : zone_input(z.config(), r.objects);
            r.zones.push_back(z.update(in.distance_m, in.intrusion, r.time_s, ok));
        }
        const auto t4 = Clock::now();
        r.calibration_loaded = calibration.has_value();
        r.frames_processed = ++processed;
        if (!r.objects.empty()) ++measured_frames;
        r.stages = {{"health", ms_between(t0, t1)}, {"detect", mt.detect_ms}, {"measure", mt.measure_ms},
                    {"motion", ms_between(t2, t3)}, {"zones", ms_between(t3, t4)}};
        r.latency_ms = static_cast<double>(monotonic_ns() - frame.arrival_ns) / 1e6;
        r.arrival_ns = frame.arrival_ns;
        if (modbus) modbus->set_dropped_frames(mailbox.dropped());
        for (auto& s : sinks) s->publish(r);
        const double total = ms_between(t0, Clock::now());
        proc_ms.push_back(total);
        for (const auto& sgt : r.stages) stage_ms[sgt.name].push_back(sgt.ms);
        if (budget_ms && total > *budget_ms) {
            ++overrun_run;
            log::rate_limited(log::Level::Warn, "overrun", "processing took " + fmt(total) + " ms, over the budget of " +
                                                               fmt(*budget_ms) + " ms");
        } else {
            overrun_run = 0;
        }
        last = r;
        post_status(r);
    }
    notify::stopping();
    if (g_stop) log::info("stop requested: outputs de-energized");
    capture.stop();
    if (store.enabled() && motion) {
        std::string err;
        if (!store.save_counts(motion->counts(), err)) log::error("counts not saved at exit: " + err);
    }
    if (motion) carry.counts = motion->counts();
    for (auto& s : sinks) s->finish();

    const double wall_s = std::chrono::duration<double>(Clock::now() - t_start).count();
    std::ostringstream os;
    os << "summary: " << processed << " frames processed in " << fmt(wall_s, 2) << " s ("
       << fmt(wall_s > 0 ? static_cast<double>(processed) / wall_s : 0, 1) << " fps), " << capture.stats().corrupt
       << " corrupt frames skipped, " << mailbox.dropped() << " dropped by the newest-frame policy (" << source->driver_drops() << " more in the driver), " << measured_frames
       << " frames with objects; processing median " << fmt(percentile(proc_ms, 0.5)) << " ms, p99 "
       << fmt(percentile(proc_ms, 0.99)) << " ms";
    for (const auto& l : last.lines) os << "; line " << l.name << " in " << l.in << " out " << l.out;
    for (const auto& s : sinks) {
        const auto st = s->stats();
        os << "; " << s->name() << " " << st.written << " written";
        if (st.dropped) os << ", " << st.dropped << " dropped";
        if (st.failed) os << ", FAILED";
    }
    log::info(os.str());
    return exit_code;
}

}  // namespace ranged
