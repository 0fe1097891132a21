#include "app/session.hpp"

#include <algorithm>
#include <cstdio>
#include <sstream>

#include <nlohmann/json.hpp>

#include "common/log.hpp"
#include "common/startup_error.hpp"
#include "io/console_sink.hpp"
#include "io/fault_log_sink.hpp"
#include "io/gpio_sink.hpp"
#include "io/jsonl_sink.hpp"
#ifdef RANGED_HAVE_MQTT
#include "io/mqtt_sink.hpp"
#endif
#ifdef RANGED_HAVE_HTTP
#include "io/http_sink.hpp"
#endif
#include "io/modbus_sink.hpp"
#include "io/serial_sink.hpp"
#include "io/systemd_status_sink.hpp"
#include "vision/ranging.hpp"
#include "common/text.hpp"

namespace ranged {

Session::Session(const Config& config, const Options& options, Carry& carry) : store_(config.state.path) {
    open_source(config, options);
    std::vector<ZoneSetting> zone_settings;
    for (const auto& z : config.zones) {
        zone_settings.push_back({z.name, z.distance_m, z.hysteresis_m});
        zone_settings.back().region_px = z.region_px;
    }
    std::vector<LineSetting> line_settings;
    for (const auto& l : config.lines) line_settings.push_back({l.name, l.from_px, l.to_px, {}, {}, std::nullopt});
    const Overrides saved = restore_settings(config, zone_settings, line_settings);
    control_ = std::make_unique<ControlState>(zone_settings, line_settings);
    control_->reset(zone_settings, line_settings, saved.classes);
    if (saved.camera) control_->reset_camera(*saved.camera);
    // The processing budget: a recording has no deadline unless one is configured.
    std::optional<double> budget_ms;
    if (config.faults.overrun_ms) budget_ms = *config.faults.overrun_ms;
    else if (source_->live()) budget_ms = 1000.0 / source_->fps();
    processor_ = std::make_unique<FrameProcessor>(config, make_ranging(config), *control_, store_, budget_ms);
    processor_->apply_overrides(saved);
    if (settings_refused_) processor_->refuse_saved_settings(settings_refused_why_);
    restore_counts(config, carry);
    build_sinks(config, options, carry);
    lossless_ = !source_->live();
    paced_ = lossless_ && !options.fast;
    max_frames_ = options.frames.value_or(0);
    banner(config);
}

Session::~Session() {
    Carry ignored;
    finish(ignored);
}

void Session::open_source(const Config& config, const Options& opt) {
    std::string error;
    source_ = make_configured_source(config, {opt.source, opt.left, opt.right, opt.loop}, error);
    if (!source_) throw StartupError(error);
    if (source_->open(error)) return;
    // A camera that is not there yet (a USB camera that enumerates late) is what a camera lost while running
    // is: a fault, outputs off, re-opened with backoff. Exiting would drive systemd into its restart limit.
    if (!source_->live() || !source_->absent()) throw StartupError(error);
    log::error(error + ": the camera is not there at start (fault camera_lost); waiting for it, re-opening with backoff");
    start_error_ = error;  // the capture thread starts by re-opening
}

Overrides Session::restore_settings(const Config& config, std::vector<ZoneSetting>& zones,
                                   std::vector<LineSetting>& lines) {
    // Values changed at run time (Modbus, MQTT, the web page) are overrides kept in the state folder, applied
    // over the config at start, each named in the log with its origin and time. One the config has been edited
    // under since (its values are no longer those the override replaced) is dropped: the file is the newer intent.
    Overrides applied;
    if (!store_.enabled()) return applied;
    std::string err;
    if (!store_.prepare(err)) throw StartupError(err);
    bool dropped = false;
    const Overrides saved = store_.load_overrides(err);
    auto from = [&](const std::string& origin, const std::string& time) {
        return " (" + (origin.empty() ? std::string("modbus") : origin) + (time.empty() ? "" : " at " + time) + ", " +
               config.state.path + "/settings.json)";
    };
    for (const auto& s : saved.zones) {
        for (auto& z : zones) {
            if (z.name != s.name) continue;
            const std::string said = from(s.origin, s.time_utc);
            if ((s.config_distance_m && *s.config_distance_m != z.distance_m) ||
                (s.config_hysteresis_m && *s.config_hysteresis_m != z.hysteresis_m) ||
                (s.config_region_px && *s.config_region_px != z.region_px)) {
                log::info("zone " + s.name + ": the override distance_m " + fixed(s.distance_m, 3) + ", hysteresis_m " +
                          fixed(s.hysteresis_m, 3) + (s.config_region_px ? ", region_px drawn" : "") + said +
                          " is dropped: the config was changed since (it has " + fixed(z.distance_m, 3) + ", " +
                          fixed(z.hysteresis_m, 3) + ")");
                dropped = true;
                continue;
            }
            if (s.distance_m == z.distance_m && s.hysteresis_m == z.hysteresis_m && !s.config_region_px) {
                dropped = true;  // the config's own values (older files kept every zone): no override
                continue;
            }
            ZoneSetting o = s;
            if (!o.config_distance_m) o.config_distance_m = z.distance_m;  // a file from before they were kept
            if (!o.config_hysteresis_m) o.config_hysteresis_m = z.hysteresis_m;
            if (!o.config_region_px) o.region_px = z.region_px;
            if (o.origin.empty()) o.origin = "modbus";
            z = o;
            applied.zones.push_back(o);
            log::info("zone " + s.name + ": distance_m " + fixed(s.distance_m, 3) + ", hysteresis_m " +
                      fixed(s.hysteresis_m, 3) + (s.config_region_px ? ", region_px drawn" : "") + " override" + said);
        }
    }
    for (const auto& s : saved.lines) {
        for (auto& l : lines) {
            if (l.name != s.name) continue;
            if (s.config_px && (s.config_px->first != l.from_px || s.config_px->second != l.to_px)) {
                log::info("line " + s.name + ": the override" + from(s.origin, s.time_utc) +
                          " is dropped: the config was changed since");
                dropped = true;
                continue;
            }
            LineSetting o = s;
            o.config_px = std::make_pair(l.from_px, l.to_px);
            l = o;
            applied.lines.push_back(o);
            log::info("line " + s.name + ": end points override" + from(s.origin, s.time_utc));
        }
    }
    for (const auto& s : saved.classes) {
        const auto it = std::find_if(config.objects.begin(), config.objects.end(),
                                     [&](const ObjectClass& o) { return o.name == s.name; });
        const bool in_config = it != config.objects.end();
        if (in_config != s.config_class.has_value() || (in_config && !same_taught_keys(*it, *s.config_class))) {
            log::info("object " + s.name + ": the class taught" + from(s.origin, s.time_utc) +
                      " is dropped: the config was changed since");
            dropped = true;
            continue;
        }
        applied.classes.push_back(s);
        log::info("object " + s.name + ": class taught" + from(s.origin, s.time_utc) +
                  (in_config ? ", over the config's" : ", not in the config"));
    }
    if (saved.camera) {
        // Set on the camera now, before the first frame; a camera that refuses them (another camera on the
        // port, a recording given on the command line) runs with the URI's values, and the override is dropped.
        const std::string said = from(saved.camera->origin, saved.camera->time_utc);
        if (!start_error_.empty()) {
            // Kept: the capture thread sets it on the camera when it comes (as after any re-open).
            applied.camera = saved.camera;
            log::info("camera: exposure and gain override" + said + ", set when the camera is there");
        } else if (auto why = source_->set_controls({saved.camera->exposure_us, saved.camera->gain})) {
            log::warn("camera: exposure and gain override" + said + " not applied: " + *why + "; dropped");
            dropped = true;
        } else {
            applied.camera = saved.camera;
            log::info("camera: exposure and gain override" + said);
        }
    }
    if (dropped && err.empty()) {
        std::string why;
        if (!store_.save_overrides(applied, why)) log::error("overrides not saved: " + why);
    }
    if (!err.empty()) {
        // Refused whole: the config's values stay in force, and the fault says the saved ones were not applied.
        std::string kept;
        const bool moved = store_.keep_aside("settings.json", kept);
        log::error(err + "; the config's zone values apply, and its lines and classes (fault state_invalid" +
                   (moved ? ", the file is kept as " + kept : std::string()) + ")");
        settings_refused_ = true;
        settings_refused_why_ = err + (moved ? "; kept as " + kept : std::string());
    }
    return applied;
}

void Session::restore_counts(const Config& config, const Carry& carry) {
    if (store_.enabled()) {
        std::string err;
        const auto counts = store_.load_counts(err);
        if (!err.empty()) {
            std::string kept;
            const bool moved = store_.keep_aside("counts.json", kept);
            log::error(err + " (fault state_invalid until the counts are reset; " +
                       (moved ? "the file is kept as " + kept : "the file is left as it is and not overwritten") + ")");
            processor_->refuse_saved_counts(moved, err + (moved ? "; kept as " + kept : std::string()));
        }
        if (processor_->counting() && !counts.empty()) {
            processor_->restore_counts(counts);
            log::info("counts restored from " + config.state.path + "/counts.json");
        }
    } else {
        processor_->restore_counts(carry.counts);
    }
}

void Session::build_sinks(const Config& config, const Options& opt, Carry& carry) {
    const bool lossless = !source_->live();
    // GPIO first: the outputs follow the decision before any slower sink runs.
    std::unique_ptr<GpioLines> adopted;
    if (carry.gpio_lines && config.gpio && carry.gpio_key == GpioSink::key(config)) adopted = std::move(carry.gpio_lines);
    if (carry.gpio_lines) {
        carry.gpio_lines->release();  // the new config drives other lines, or none: these de-energize now
        carry.gpio_lines.reset();
    }
    if (config.gpio) {
        const bool kept = adopted != nullptr;
        auto g = std::make_unique<GpioSink>(config, *control_, std::move(adopted));
        log::info("GPIO outputs on " + g->describe() +
                  (kept ? " (kept as they were across the reload, until the first frame or stale_ms)"
                        : " (all de-energized until the first good frame)"));
        gpio_ = g.get();
        sinks_.push_back(std::move(g));
    }
    const std::optional<std::string> jsonl = opt.jsonl ? opt.jsonl : config.jsonl_path;
    if (jsonl)
        sinks_.push_back(std::make_unique<JsonlSink>(
            *jsonl, lossless, static_cast<uint64_t>(config.jsonl_max_size_mb * 1e6), config.jsonl_max_files,
            carry.reloaded));
    if (config.serial) sinks_.push_back(std::make_unique<SerialSink>(*config.serial, lossless));
    if (opt.console) sinks_.push_back(std::make_unique<ConsoleSink>());
    // The config file as JSON, read once for the outputs that publish the effective config.
    nlohmann::ordered_json config_json = nlohmann::ordered_json::object();
    if (config.http || config.mqtt) {
        config_json = nlohmann::ordered_json::parse(config_file_as_json(config.file), nullptr, false);
        if (config_json.is_discarded()) config_json = nlohmann::ordered_json::object();
    }
    if (config.http) {
#ifdef RANGED_HAVE_HTTP
        auto h = std::make_unique<HttpSink>(*config.http, config, *control_, config_json);
        log::info(h->describe());
        sinks_.push_back(std::move(h));
#else
        throw StartupError("outputs.http: this build has no web page (cpp-httplib was not found when it was built)");
#endif
    }
    if (config.mqtt) {
#ifdef RANGED_HAVE_MQTT
        std::vector<std::string> zone_names, line_names;
        for (const auto& z : config.zones) zone_names.push_back(z.name);
        for (const auto& l : config.lines) line_names.push_back(l.name);
        auto m = std::make_unique<MqttSink>(*config.mqtt, *control_, zone_names, line_names, config_json);
        log::info(m->describe());
        sinks_.push_back(std::move(m));
#else
        throw StartupError("outputs.mqtt: this build has no MQTT (libmosquitto was not found when it was built)");
#endif
    }
    if (config.modbus) {
        std::vector<std::string> class_names;
        for (const auto& o : config.objects) class_names.push_back(o.name);
        auto m = std::make_unique<ModbusSink>(*config.modbus, *control_, class_names, config.zones.size(),
                                              config.lines.size());
        log::info(m->describe() + " listening");
        sinks_.push_back(std::move(m));
    }
    for (const auto& s : sinks_) outputs_.push_back(s.get());
    // Internal sinks: the journal's fault lines and systemd's status line.
    sinks_.push_back(std::make_unique<FaultLogSink>(config.faults.stale_ms));
    sinks_.push_back(std::make_unique<SystemdStatusSink>());
}

void Session::banner(const Config& config) const {
    const double frame_period_ms = 1000.0 / source_->fps();
    const int lag = processor_->ranging().filter_lag_frames();
    const int confirm = processor_->worst_case_confirm_frames();
    // Worst case (docs/architecture.md, response time): capture latency + confirmation frames x period +
    // processing + output.
    const double response_ms = frame_period_ms /*capture*/ + (confirm + lag) * frame_period_ms + frame_period_ms;
    std::ostringstream os;
    os << "ranged " << RANGED_VERSION << ": " << processor_->ranging().kind() << ", source " << source_->describe()
       << ", " << processor_->ranging().describe() << ", " << config.objects.size() << " object classes, "
       << config.zones.size() << " zones, " << config.lines.size() << " lines; worst-case response "
       << fixed(response_ms, 0) << " ms (" << confirm << " confirmation + " << lag << " filter frames at "
       << fixed(source_->fps(), 1) << " fps); outputs ";
    std::string names;
    for (const auto* s : outputs_) names += (names.empty() ? "" : ", ") + s->name();
    os << (names.empty() ? std::string("none") : names);
    log::info(os.str());
}

void Session::start() {
    mailbox_ = std::make_unique<Mailbox<Frame>>(lossless_ ? MailboxPolicy::Lossless : MailboxPolicy::Newest);
    capture_ = std::make_unique<CaptureThread>(*source_, *mailbox_, paced_, max_frames_, start_error_, control_.get());
}

FrameContext Session::context() const {
    FrameContext c;
    for (const auto* s : outputs_) {
        const SinkStats st = s->stats();  // one copy: a writer thread may clear `failed` meanwhile
        if (!st.failed) continue;
        c.sink_failed = true;
        c.failed_sinks += (c.failed_sinks.empty() ? "" : ", ") + s->name() + (st.why.empty() ? "" : " (" + st.why + ")");
    }
    if (capture_) c.camera_error = capture_->last_error();
    c.dropped_frames = mailbox_ ? mailbox_->dropped() : 0;
    return c;
}

void Session::publish(const Report& report) {
    for (auto& s : sinks_) s->publish(report);
}

void Session::publish_idle(const Report& report) {
    for (auto& s : sinks_) s->publish_idle(report);
}

void Session::finish(Carry& carry, bool reloading) {
    if (finished_) return;
    finished_ = true;
    if (capture_) capture_->stop();
    std::string err;
    if (!processor_->save_counts(err)) log::error("counts not saved at exit: " + err);
    if (processor_->counting()) carry.counts = processor_->counts();
    if (reloading && gpio_) {
        carry.gpio_key = gpio_->key();
        carry.gpio_lines = gpio_->hand_over();
    }
    for (auto& s : sinks_) s->finish();
}

}  // namespace ranged
