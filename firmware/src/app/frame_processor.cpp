#include "app/frame_processor.hpp"

#include <algorithm>
#include <cstdio>
#include <ctime>

#include "common/clock.hpp"
#include "common/log.hpp"
#include "common/text.hpp"

namespace ranged {

FrameProcessor::FrameProcessor(const Config& config, std::unique_ptr<Ranging> ranging, ControlState& control,
                               const StateStore& store, std::optional<double> budget_ms)
    : config_(config),
      ranging_(std::move(ranging)),
      control_(control),
      store_(store),
      budget_ms_(budget_ms),
      health_(config.faults),
      applied_version_(control.version()) {
    live_ = config_;
    if (config_.motion.enabled) motion_.emplace(config_.lines, config_.motion);
    for (const auto& z : config_.zones) {
        zones_.emplace_back(z);
        ranged_thresholds_.emplace_back(z.distance_m, z.hysteresis_m);  // what the ranging was made with
    }
}

void FrameProcessor::apply_overrides(const Overrides& saved) {
    for (const auto& s : saved.zones)
        for (size_t k = 0; k < zones_.size(); ++k) {
            if (zones_[k].config().name != s.name) continue;
            zones_[k].set_thresholds(s.distance_m, s.hysteresis_m);
            if (s.config_region_px) zones_[k].set_region(s.region_px), live_.zones[k].region_px = s.region_px;
        }
    for (const auto& s : saved.lines)
        for (size_t k = 0; k < live_.lines.size(); ++k) {
            if (live_.lines[k].name != s.name) continue;
            live_.lines[k].from_px = s.from_px, live_.lines[k].to_px = s.to_px;
            if (motion_) motion_->set_line(k, s.from_px, s.to_px);
        }
    overrides_ = saved;
    bool stereo_region = false;
    for (const auto& s : saved.zones)
        for (const auto& z : config_.zones)
            if (z.name == s.name && s.config_region_px && z.source == ZoneSource::Stereo) stereo_region = true;
    if (!saved.classes.empty() || stereo_region) {
        applied_classes_ = saved.classes;
        rebuild_ranging("the overrides restored at start");
    }
}

void FrameProcessor::check_overrides_against(cv::Size frame) {
    auto zones = control_.zones();
    auto lines = control_.lines();
    std::string why;
    bool stereo_region = false;
    for (size_t k = 0; k < zones_.size() && k < zones.size(); ++k) {
        const ZoneConfig& file = config_.zones[k];
        if (zones[k].region_px == file.region_px) continue;
        const auto problem = region_problem(zones[k].region_px, frame.width, frame.height);
        if (!problem) continue;
        why += (why.empty() ? "" : "; ") + ("zone " + file.name + ": the saved region_px: " + *problem);
        zones[k].region_px = file.region_px;
        zones_[k].set_region(file.region_px);
        live_.zones[k].region_px = file.region_px;
        stereo_region = stereo_region || file.source == ZoneSource::Stereo;
        for (auto& o : overrides_.zones)
            if (o.name == file.name) o.region_px = file.region_px, o.config_region_px.reset();
    }
    for (size_t k = 0; k < config_.lines.size() && k < lines.size(); ++k) {
        const LineConfig& file = config_.lines[k];
        if (lines[k].from_px == file.from_px && lines[k].to_px == file.to_px) continue;
        const auto problem = line_problem(lines[k].from_px, lines[k].to_px, frame.width, frame.height);
        if (!problem) continue;
        why += (why.empty() ? "" : "; ") + ("line " + file.name + ": the saved end points: " + *problem);
        lines[k].from_px = file.from_px, lines[k].to_px = file.to_px;
        live_.lines[k] = file;
        if (motion_) motion_->set_line(k, file.from_px, file.to_px);
        overrides_.lines.erase(std::remove_if(overrides_.lines.begin(), overrides_.lines.end(),
                                              [&](const LineSetting& o) { return o.name == file.name; }),
                               overrides_.lines.end());
    }
    if (why.empty()) return;
    // A region or line drawn on frames of another size (the camera's size changed since): the config's apply,
    // as a write of it now would be refused, and the fault says so until the next write.
    const uint64_t version = control_.version();
    control_.reset(zones, lines, control_.classes());
    applied_version_ = version;
    overrides_.zones.erase(std::remove_if(overrides_.zones.begin(), overrides_.zones.end(),
                                          [&](const ZoneSetting& o) {
                                              for (const auto& z : config_.zones)
                                                  if (z.name == o.name)
                                                      return !o.config_region_px && o.distance_m == z.distance_m &&
                                                             o.hysteresis_m == z.hysteresis_m;
                                              return false;
                                          }),
                           overrides_.zones.end());
    log::error(why + " (frames are " + std::to_string(frame.width) + "x" + std::to_string(frame.height) +
               "); the config's apply (fault state_invalid until the next write)");
    save_overrides();
    settings_refused_ = true;
    settings_refused_why_ = why;
    if (stereo_region) rebuild_ranging("a saved stereo region outside the frames");
}

std::vector<ObjectClass> FrameProcessor::classes_with(const std::vector<ClassSetting>& taught) const {
    std::vector<ObjectClass> out = config_.objects;
    for (const auto& t : taught) {
        auto it = std::find_if(out.begin(), out.end(), [&](const ObjectClass& c) { return c.name == t.name; });
        if (it != out.end()) *it = apply_class_setting(t, *it);
        else out.push_back(apply_class_setting(t, std::nullopt));
    }
    return out;
}

bool FrameProcessor::rebuild_ranging(const std::string& why) {
    Config next = live_;
    next.objects = classes_with(applied_classes_);
    for (size_t k = 0; k < zones_.size(); ++k) {
        next.zones[k].region_px = zones_[k].config().region_px;
        next.zones[k].distance_m = zones_[k].config().distance_m;
        next.zones[k].hysteresis_m = zones_[k].config().hysteresis_m;
    }
    try {
        auto ranging = make_ranging(next);
        ranging_ = std::move(ranging);
    } catch (const std::exception& e) {
        // What start-up accepted cannot fail here but for a file gone since (a calibration): keep what runs.
        log::error("ranging not rebuilt for " + why + ": " + e.what() + "; the ranging in force stays");
        return false;
    }
    live_ = next;
    for (size_t k = 0; k < zones_.size(); ++k)
        ranged_thresholds_[k] = {next.zones[k].distance_m, next.zones[k].hysteresis_m};
    first_frame_done_ = false;
    log::info("ranging rebuilt for " + why + ": " + std::to_string(next.objects.size()) + " object class(es)");
    return true;
}

namespace {

std::string points_text(const std::vector<PointPx>& points) {
    if (points.empty()) return "[] (the whole image)";
    std::string out;
    for (const auto& p : points) out += (out.empty() ? "[" : ", [") + fixed(p.x, 0) + ", " + fixed(p.y, 0) + "]";
    return points.size() == 1 ? out : "[" + out + "]";
}

std::string utc_now() {
    const std::time_t t = std::time(nullptr);
    std::tm tm{};
    gmtime_r(&t, &tm);
    char buf[32];
    std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
    return buf;
}

}  // namespace

void FrameProcessor::save_overrides() {
    if (!store_.enabled()) return;
    std::string err;
    const bool ok = store_.save_overrides(overrides_, err);
    note_save(ok, "overrides", err);
    // The written values replace the refused file: the operator has set them.
    if (ok) settings_refused_ = false;
}

void FrameProcessor::restore_counts(const std::vector<LineReport>& counts) {
    if (motion_ && !counts.empty()) motion_->set_counts(counts);
}

std::vector<LineReport> FrameProcessor::counts() const {
    if (motion_) return motion_->counts();
    return {};
}

bool FrameProcessor::save_counts(std::string& error) const {
    if (!store_.enabled() || !motion_ || counts_save_blocked_) return true;
    return store_.save_counts(motion_->counts(), error);
}

void FrameProcessor::refuse_saved_counts(bool kept_aside, std::string why) {
    counts_refused_ = true;
    counts_save_blocked_ = !kept_aside;
    counts_refused_why_ = std::move(why);
}

void FrameProcessor::refuse_saved_settings(std::string why) {
    settings_refused_ = true;
    settings_refused_why_ = std::move(why);
}

FaultBits FrameProcessor::state_faults(FaultCauses& causes) const {
    FaultBits f = 0;
    if (counts_refused_ || settings_refused_) {
        f |= fault_bit(Fault::StateInvalid);
        std::string why = counts_refused_ ? counts_refused_why_ : std::string();
        if (settings_refused_ && !settings_refused_why_.empty())
            why += (why.empty() ? "" : "; ") + settings_refused_why_;
        set_cause(causes, Fault::StateInvalid, why);
    }
    if (save_failed_) {
        f |= fault_bit(Fault::StateUnwritable);
        set_cause(causes, Fault::StateUnwritable, save_failed_why_);
    }
    return f;
}

void FrameProcessor::note_save(bool ok, const std::string& what, const std::string& error) {
    if (!ok) log::rate_limited(log::Level::Error, "save", what + " not saved: " + error + " (fault state_unwritable)");
    else if (save_failed_) log::info(what + " saved again");
    save_failed_ = !ok;
    save_failed_why_ = ok ? std::string() : what + " not saved: " + error;
}

int FrameProcessor::worst_case_confirm_frames() const {
    int confirm = 0;
    for (const auto& z : config_.zones) confirm = std::max(confirm, z.on_delay_frames);
    return confirm;
}

void FrameProcessor::apply_commands() {
    // Clearing the overrides (a Modbus coil): every zone back to the config's values, at this frame boundary.
    if (const std::string who = control_.take_clear_overrides(); !who.empty()) {
        std::vector<ZoneSetting> from_config;
        bool stereo_region = false;
        for (size_t k = 0; k < zones_.size(); ++k) {
            const auto& c = config_.zones[k];
            ZoneSetting z{c.name, c.distance_m, c.hysteresis_m};
            z.region_px = c.region_px;
            from_config.push_back(z);
            zones_[k].set_thresholds(c.distance_m, c.hysteresis_m);
            if (c.source == ZoneSource::Stereo && zones_[k].config().region_px != c.region_px) stereo_region = true;
            zones_[k].set_region(c.region_px);
            live_.zones[k].region_px = c.region_px;
        }
        std::vector<LineSetting> lines;
        for (size_t k = 0; k < config_.lines.size(); ++k) {
            const auto& l = config_.lines[k];
            lines.push_back({l.name, l.from_px, l.to_px, {}, {}, std::nullopt});
            if (motion_ && (live_.lines[k].from_px != l.from_px || live_.lines[k].to_px != l.to_px))
                motion_->set_line(k, l.from_px, l.to_px);
            live_.lines[k] = l;
        }
        // The version before the reset: a write arriving from here on is a new one, applied on the next frame.
        const uint64_t version = control_.version();
        control_.reset(from_config, lines);
        std::string also;
        if (!overrides_.lines.empty())
            also += ", " + std::to_string(overrides_.lines.size()) + " line(s) back to the config's end points";
        if (!overrides_.classes.empty())
            also += ", " + std::to_string(overrides_.classes.size()) + " taught class(es) dropped";
        log::info("overrides cleared (" + who + "): " + std::to_string(overrides_.zones.size()) +
                  " zone(s) back to the config's values" + also);
        if (overrides_.camera)
            log::info("overrides cleared: the camera keeps its exposure and gain until the daemon restarts (then the "
                      "URI's)");
        control_.reset_camera({});
        overrides_ = {};
        if (!applied_classes_.empty() || stereo_region) {
            applied_classes_.clear();
            rebuild_ranging("the overrides cleared");
        }
        applied_version_ = version;
        save_overrides();
    }
    // Values changed at run time go one way: checked by the write rules where they arrive, applied here at a
    // frame boundary, logged with their origin, kept as overrides of the config in the state folder.
    if (control_.version() != applied_version_) {
        applied_version_ = control_.version();
        const auto now = control_.zones();
        std::vector<ZoneSetting> overrides;
        bool stereo_region = false;
        for (size_t k = 0; k < zones_.size() && k < now.size(); ++k) {
            const ZoneConfig before = zones_[k].config();
            const ZoneConfig& file = config_.zones[k];
            const bool changed = before.distance_m != now[k].distance_m || before.hysteresis_m != now[k].hysteresis_m;
            const bool redrawn = before.region_px != now[k].region_px;
            if (changed) {
                zones_[k].set_thresholds(now[k].distance_m, now[k].hysteresis_m);
                log::info("zone " + now[k].name + ": distance_m " + fixed(now[k].distance_m, 3) + ", hysteresis_m " +
                          fixed(now[k].hysteresis_m, 3) + " (written by " + now[k].origin + "; the config has " +
                          fixed(file.distance_m, 3) + ", " + fixed(file.hysteresis_m, 3) + ")");
            }
            if (redrawn) {
                zones_[k].set_region(now[k].region_px);
                live_.zones[k].region_px = now[k].region_px;
                if (file.source == ZoneSource::Stereo) stereo_region = true;
                log::info("zone " + now[k].name + ": region_px " + points_text(now[k].region_px) + " (drawn by " +
                          now[k].origin + "; the config has " + points_text(file.region_px) + ")");
            }
            const bool region_own = now[k].region_px != file.region_px;
            if (now[k].distance_m == file.distance_m && now[k].hysteresis_m == file.hysteresis_m && !region_own) continue;
            ZoneSetting o = now[k];
            o.config_distance_m = file.distance_m;
            o.config_hysteresis_m = file.hysteresis_m;
            if (region_own) o.config_region_px = file.region_px;
            else o.config_region_px.reset();
            o.time_utc = utc_now();
            if (!changed && !redrawn)  // an override kept as it was keeps its origin and time
                for (const auto& old : overrides_.zones)
                    if (old.name == o.name) o.origin = old.origin, o.time_utc = old.time_utc;
            overrides.push_back(o);
        }
        std::vector<LineSetting> line_overrides;
        const auto lines = control_.lines();
        for (size_t k = 0; k < lines.size() && k < config_.lines.size(); ++k) {
            const LineConfig& file = config_.lines[k];
            LineConfig& in_force = live_.lines[k];
            const bool moved = in_force.from_px != lines[k].from_px || in_force.to_px != lines[k].to_px;
            if (moved) {
                in_force.from_px = lines[k].from_px, in_force.to_px = lines[k].to_px;
                if (motion_) motion_->set_line(k, lines[k].from_px, lines[k].to_px);
                log::info("line " + file.name + ": from_px " + points_text({lines[k].from_px}) + ", to_px " +
                          points_text({lines[k].to_px}) + " (drawn by " + lines[k].origin + "; the config has " +
                          points_text({file.from_px}) + ", " + points_text({file.to_px}) + ")");
            }
            if (lines[k].from_px == file.from_px && lines[k].to_px == file.to_px) continue;
            LineSetting o = lines[k];
            o.config_px = std::make_pair(file.from_px, file.to_px);
            o.time_utc = utc_now();
            if (!moved)
                for (const auto& old : overrides_.lines)
                    if (old.name == o.name) o.origin = old.origin, o.time_utc = old.time_utc;
            line_overrides.push_back(o);
        }
        auto classes = control_.classes();
        bool taught = classes.size() != applied_classes_.size();
        for (auto& c : classes) {
            const auto it = std::find_if(config_.objects.begin(), config_.objects.end(),
                                         [&](const ObjectClass& o) { return o.name == c.name; });
            c.config_class = it != config_.objects.end() ? std::optional<ObjectClass>(*it) : std::nullopt;
            // A class as it was applied keeps its time; one taught (again) since is new.
            const auto same = std::find_if(applied_classes_.begin(), applied_classes_.end(), [&](const ClassSetting& a) {
                return a.name == c.name && a.origin == c.origin &&
                       same_taught_keys(apply_class_setting(a, std::nullopt), apply_class_setting(c, std::nullopt));
            });
            if (same != applied_classes_.end()) {
                c.time_utc = same->time_utc;
                continue;
            }
            taught = true;
            c.time_utc = utc_now();
            auto hsv = [](const std::array<int, 3>& v) {
                return "[" + std::to_string(v[0]) + ", " + std::to_string(v[1]) + ", " + std::to_string(v[2]) + "]";
            };
            log::info("object " + c.name + ": hsv_min " + hsv(c.hsv_min) + ", hsv_max " + hsv(c.hsv_max) + ", size_m " +
                      fixed(c.size_m, 3) + " (taught by " + c.origin +
                      (c.config_class ? "; over the config's class)" : "; a class the config does not have)"));
        }
        const std::vector<ClassSetting> before_classes = applied_classes_;
        if (taught) applied_classes_ = classes;
        std::optional<CameraSetting> camera;
        if (CameraSetting c = control_.camera(); !c.empty()) {
            const auto& old = overrides_.camera;
            const bool same = old && old->exposure_us == c.exposure_us && old->gain == c.gain && old->origin == c.origin;
            c.time_utc = same && !old->time_utc.empty() ? old->time_utc : utc_now();
            camera = c;
        }
        if ((taught || stereo_region) && !rebuild_ranging(taught ? "a class taught" : "a stereo zone redrawn") && taught) {
            // Not in force, so neither kept nor shown: the classes stay those the ranging runs with.
            applied_classes_ = before_classes;
            control_.reset_classes(before_classes);
            applied_version_ = control_.version();
        }
        overrides_ = {std::move(overrides), std::move(line_overrides), applied_classes_, camera};
        save_overrides();
    }
    for (int line : control_.take_count_resets()) {
        if (motion_) motion_->reset(line);
        counts_dirty_ = true;
        // A reset is the operator's acknowledgement of refused counts: new counts may overwrite them.
        counts_refused_ = counts_save_blocked_ = false;
        log::info(line < 0 ? std::string("all counts reset") : "counts of line " + std::to_string(line) + " reset");
    }
    if (control_.take_latch_reset())
        for (auto& z : zones_) z.reset_latch();
}

Report FrameProcessor::process(const Frame& frame, const FrameContext& context) {
    const auto t0 = Clock::now();
    apply_commands();
    Report r;
    r.frame = frame.index;
    r.time_s = frame.time_s;
    r.image = frame.image;
    r.right = frame.right;
    if (!overrides_checked_) {
        overrides_checked_ = true;
        check_overrides_against(frame.image.size());
    }
    if (!first_frame_done_) {
        first_frame_done_ = true;
        ranging_->first_frame(frame);
    }

    FaultCauses& causes = r.fault_causes;
    FaultBits faults = health_.check(frame.image, causes);
    const auto t1 = Clock::now();
    if (ranging_->needed() && !ranging_->calibrated()) {
        faults |= fault_bit(Fault::NoCalibration);
        set_cause(causes, Fault::NoCalibration, ranging_->calibration_problem());
    }
    if (frame.corrupt_before > 0) {
        faults |= fault_bit(Fault::CorruptFrame);
        set_cause(causes, Fault::CorruptFrame,
                  std::to_string(frame.corrupt_before) + (frame.corrupt_before == 1 ? " frame" : " frames") +
                      " before this one could not be decoded");
    }
    // Set from the frames before this one: their processing ran over the budget.
    if (overrun_run_ >= config_.faults.overrun_frames) {
        faults |= fault_bit(Fault::ProcessingOverrun);
        set_cause(causes, Fault::ProcessingOverrun,
                  "the last " + std::to_string(overrun_run_) + " frames each took over the budget of " +
                      fixed(budget_ms_.value_or(0), 1) + " ms");
    }
    // The ranging plans its search from the zones' thresholds: it hears of every change, whichever path made it.
    for (size_t k = 0; k < zones_.size(); ++k) {
        const std::pair<double, double> now{zones_[k].config().distance_m, zones_[k].config().hysteresis_m};
        if (ranged_thresholds_[k] == now) continue;
        ranging_->zone_thresholds(k, now.first, now.second);
        ranged_thresholds_[k] = now;
    }
    RangingResult ranging = ranging_->process(frame);
    if (const auto& why = ranging.misfit) {
        log::rate_limited(log::Level::Warn, "misfit", "frame " + std::to_string(frame.index) + ": " + *why +
                                                          " (fault corrupt_frame, not measured)");
        set_cause(causes, Fault::CorruptFrame, *why + ": not measured");
    }
    faults |= ranging.faults;
    for (auto& [fault, why] : ranging.causes) set_cause(causes, fault, std::move(why));
    r.objects = std::move(ranging.objects);
    ranging.zone_depth_m.resize(zones_.size());
    const auto t2 = Clock::now();
    if (motion_) {
        r.lines = motion_->process(frame.image, frame.index);
        for (auto& e : motion_->take_events()) {
            r.events.push_back(e);
            ++events_total_;
            last_event_ = e;
        }
        for (size_t k = 0; k < r.lines.size(); ++k)
            if (k >= last_counts_.size() || r.lines[k].in != last_counts_[k].in || r.lines[k].out != last_counts_[k].out)
                counts_dirty_ = true;
        last_counts_ = r.lines;
    } else {
        for (const auto& l : config_.lines) r.lines.push_back({l.name, 0, 0});
    }
    // Counts are saved at most every save_interval_s of frame time, and on exit.
    if (store_.enabled() && counts_dirty_ && !counts_save_blocked_ &&
        r.time_s - last_save_s_ >= config_.state.save_interval_s) {
        std::string err;
        note_save(store_.save_counts(r.lines, err), "counts", err);
        counts_dirty_ = false;
        last_save_s_ = r.time_s;
    }
    const auto t3 = Clock::now();

    for (const auto& o : r.objects)
        if (o.distance_m && (!r.nearest_m || *o.distance_m < *r.nearest_m)) r.nearest_m = o.distance_m;
    for (const auto& d : ranging.zone_depth_m)
        if (d && (!r.nearest_m || *d < *r.nearest_m)) r.nearest_m = d;
    if (context.sink_failed) {
        faults |= fault_bit(Fault::SinkFailed);
        if (!context.failed_sinks.empty()) set_cause(causes, Fault::SinkFailed, "failed: " + context.failed_sinks);
    }
    faults |= state_faults(causes);
    r.faults = faults;
    if (faults == 0) ever_good_ = true;
    // Until the first good frame every output stays de-energized (start-up is not "all well").
    const bool ok = faults == 0 && ever_good_;
    for (size_t k = 0; k < zones_.size(); ++k) {
        auto& z = zones_[k];
        const ZoneInput in = z.config().source == ZoneSource::Stereo ? ZoneInput{ranging.zone_depth_m[k], false}
                                                                     : zone_input(z.config(), r.objects);
        r.zones.push_back(z.update(in.distance_m, in.intrusion, r.time_s, ok));
    }
    const auto t4 = Clock::now();
    r.calibration_loaded = ranging_->calibrated();
    r.frames_processed = ++processed_;
    r.events_total = events_total_;
    r.last_event = last_event_;
    r.dropped_frames = context.dropped_frames;
    if (!r.objects.empty()) ++measured_frames_;
    r.stages = {{"health", ms_between(t0, t1)}};
    r.stages.insert(r.stages.end(), ranging.stages.begin(), ranging.stages.end());
    if (motion_) r.stages.push_back({"motion", ms_between(t2, t3)});
    r.stages.push_back({"zones", ms_between(t3, t4)});
    r.latency_ms = static_cast<double>(monotonic_ns() - frame.arrival_ns) / 1e6;
    r.arrival_ns = frame.arrival_ns;
    last_ = r;
    return r;
}

Report FrameProcessor::idle(bool stale, bool lost, const FrameContext& context) {
    // No frame for stale_ms, or the camera is gone: every output goes to its safe state until frames return.
    Report idle = last_;
    idle.has_frame = false;
    idle.events.clear();  // counted once, on the record of their frame
    if (stale) {
        idle.faults |= fault_bit(Fault::StaleFrames);
        set_cause(idle.fault_causes, Fault::StaleFrames,
                  "no frame for " + fixed(context.since_frame_ms, 0) + " ms (stale_ms " +
                      std::to_string(config_.faults.stale_ms) + ")");
    }
    if (lost) {
        idle.faults |= fault_bit(Fault::CameraLost);
        if (!context.camera_error.empty())
            set_cause(idle.fault_causes, Fault::CameraLost, context.camera_error + "; re-opening with backoff");
    }
    idle.dropped_frames = context.dropped_frames;
    for (auto& z : idle.zones) z.output_on = false;
    return idle;
}

void FrameProcessor::account(double total_ms) {
    if (budget_ms_ && total_ms > *budget_ms_) {
        ++overrun_run_;
        log::rate_limited(log::Level::Warn, "overrun", "processing took " + fixed(total_ms, 2) +
                                                           " ms, over the budget of " + fixed(*budget_ms_, 2) + " ms");
    } else {
        overrun_run_ = 0;
    }
}

}  // namespace ranged
