// MQTT sink: libmosquitto on its own thread (docs/mqtt.md).
#include "io/mqtt_sink.hpp"

#include <mosquitto.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <cmath>
#include <fstream>
#include <sstream>

#include "common/faults.hpp"
#include "common/log.hpp"
#include "common/startup_error.hpp"
#include "common/text.hpp"
#include "common/secret_file.hpp"
#include "io/effective_config.hpp"
#include "io/record_format.hpp"

namespace ranged {

namespace {

using Clock = std::chrono::steady_clock;
using nlohmann::ordered_json;

// Reconnect backoff: from half a second, doubling, to half a minute (a broker restart is seconds; an outage
// should not be hammered).
constexpr auto kBackoffMin = std::chrono::milliseconds(500);
constexpr auto kBackoffMax = std::chrono::seconds(30);
// At most this many messages handed to libmosquitto and not yet written or acknowledged: beyond it they wait in
// our own bounded slots, so a slow broker never grows libmosquitto's unbounded queue.
constexpr int64_t kMaxUnacked = 200;
// A TLS handshake the broker ends shows as a protocol error or a lost connection: what to look at.
constexpr const char* kTlsHint =
    " (TLS: does the broker require a client certificate (cert_file, key_file), and does ca_file sign its certificate?)";

void need_readable(const std::string& path, const char* what) {
    if (path.empty()) return;
    std::ifstream f(path);
    if (!f) throw StartupError(path + ": cannot read the MQTT " + std::string(what));
}

struct LibInit {
    LibInit() { mosquitto_lib_init(); }
    ~LibInit() { mosquitto_lib_cleanup(); }
};

std::string lines_json(const Report& r) {
    ordered_json lines = ordered_json::array();
    for (const auto& l : r.lines) lines.push_back({{"name", l.name}, {"in", l.in}, {"out", l.out}});
    return ordered_json{{"frame", r.frame}, {"lines", lines}, {"events_total", r.events_total}}.dump();
}

}  // namespace

MqttSink::MqttSink(const MqttConfig& config, ControlState& control, std::vector<std::string> zone_names,
                   std::vector<std::string> line_names, ordered_json config_json)
    : config_(config),
      control_(control),
      zone_names_(std::move(zone_names)),
      line_names_(std::move(line_names)),
      config_json_(std::move(config_json)) {
    static LibInit init;
    if (!config_.password_file.empty()) {
        const auto secret = read_secret_file(config_.password_file);
        if (!secret) throw StartupError(config_.password_file + ": cannot read the MQTT password file");
        password_ = *secret;
    }
    need_readable(config_.ca_file, "CA file");
    need_readable(config_.cert_file, "client certificate");
    need_readable(config_.key_file, "client key");
    // A persistent session (clean_session false) under a fixed client id: QoS 1 events in flight when the
    // connection drops are sent again on reconnect.
    mosq_ = mosquitto_new(config_.client_id.c_str(), false, this);
    if (!mosq_) throw StartupError("outputs.mqtt: the MQTT client could not be made (out of memory?)");
    mosquitto_int_option(mosq_, MOSQ_OPT_PROTOCOL_VERSION, MQTT_PROTOCOL_V311);
    if (!config_.username.empty() &&
        mosquitto_username_pw_set(mosq_, config_.username.c_str(), password_.empty() ? nullptr : password_.c_str()) !=
            MOSQ_ERR_SUCCESS)
    {
        mosquitto_destroy(mosq_);
        mosq_ = nullptr;
        throw StartupError("outputs.mqtt.username: refused by libmosquitto");
    }
    if (config_.tls) {
        // Without a ca_file, the system's CAs as OpenSSL finds them (not a hashed folder some systems lack).
        if (config_.ca_file.empty()) mosquitto_int_option(mosq_, MOSQ_OPT_TLS_USE_OS_CERTS, 1);
        const int rc = mosquitto_tls_set(mosq_, config_.ca_file.empty() ? nullptr : config_.ca_file.c_str(), nullptr,
                                         config_.cert_file.empty() ? nullptr : config_.cert_file.c_str(),
                                         config_.key_file.empty() ? nullptr : config_.key_file.c_str(), nullptr);
        if (rc != MOSQ_ERR_SUCCESS && !(rc == MOSQ_ERR_INVAL && config_.ca_file.empty() && config_.cert_file.empty())) {
            mosquitto_destroy(mosq_);
            mosq_ = nullptr;
            throw StartupError("outputs.mqtt: TLS setup failed: " + std::string(mosquitto_strerror(rc)));
        }
    }
    const std::string will = topic("state");
    mosquitto_will_set(mosq_, will.c_str(), 7, "offline", 1, true);
    mosquitto_connect_callback_set(mosq_, &MqttSink::on_connect);
    mosquitto_disconnect_callback_set(mosq_, &MqttSink::on_disconnect);
    mosquitto_publish_callback_set(mosq_, &MqttSink::on_publish);
    mosquitto_message_callback_set(mosq_, &MqttSink::on_message);
    // The zones as they are in effect (the config, with the overrides restored at start applied).
    settings_seen_ = control_.settings_changes();
    file_json_ = config_json_;  // the effective config is made from the file's each time, never from itself
    config_json_ = effective_config(file_json_, control_, false);
    pending_.config = config_json_.dump();
    stats_.failed = config_.required;  // until the first connection
    stats_.why = "not connected to " + config_.broker + " yet";
    thread_ = std::thread([this] { run(); });
}

MqttSink::~MqttSink() {
    finish();
    if (mosq_) mosquitto_destroy(mosq_);
}

std::string MqttSink::describe() const {
    return "MQTT " + config_.broker + " as " + config_.client_id + ", topics ranged/" + config_.sensor_id + "/" +
           (config_.write_enable ? ", commands enabled" : ", commands refused") + (config_.required ? ", required" : "");
}

SinkStats MqttSink::stats() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return stats_;
}

void MqttSink::publish(const Report& report) { stage(report, false); }

void MqttSink::publish_idle(const Report& report) {
    // No frames: the faults (stale_frames) are news; the record is not.
    if (!report.has_frame) {
        stage(report, false);
    }
}

void MqttSink::stage(const Report& r, bool force_record) {
    // What a subscriber must hear about at once: zone states, faults, counts, the objects seen, the nearest
    // distance to the centimetre. Anything else waits for record_interval_s.
    std::ostringstream key;
    for (const auto& z : r.zones) key << z.name << (z.alarm ? "A" : "-") << (z.output_on ? "1" : "0") << ';';
    key << '|' << r.faults << '|';
    for (const auto& l : r.lines) key << l.in << '/' << l.out << ';';
    key << '|';
    for (const auto& o : r.objects) key << o.id << ':' << o.class_name << ';';
    if (r.nearest_m) key << '|' << std::lround(*r.nearest_m * 100.0);
    const std::string state_key = key.str();

    std::string faults_text;
    {
        ordered_json codes = ordered_json::array(), causes = ordered_json::object();
        for (const auto& info : kFaultTable)
            if (r.faults & fault_bit(info.fault)) {
                codes.push_back(info.code);
                causes[info.code] = cause_of(r.fault_causes, info.fault);
            }
        faults_text = ordered_json{{"faults", codes}, {"causes", causes}, {"bits", r.faults}}.dump();
    }
    std::string counts_key;
    for (const auto& l : r.lines) counts_key += std::to_string(l.in) + "/" + std::to_string(l.out) + ";";
    const auto now = Clock::now();
    const bool record_due = r.has_frame && (force_record || state_key != last_state_key_ ||
                                            now - last_record_at_ >= std::chrono::duration<double>(config_.record_interval_s));
    // The effective config changes when a zone's threshold does (Modbus, MQTT, HTTP, the overrides cleared).
    const uint64_t settings = control_.settings_changes();
    std::lock_guard<std::mutex> lock(mutex_);
    if (record_due) {
        if (pending_.record) ++replaced_;
        pending_.record = format_json_record(r);
        last_record_at_ = now;
        last_state_key_ = state_key;
    }
    if (faults_text != last_faults_) {
        if (pending_.faults) ++replaced_;
        pending_.faults = faults_text;
        last_faults_ = faults_text;
    }
    // The counts are cumulative: the newest replaces any older one not sent yet, and nothing is lost.
    if (!r.lines.empty() && r.has_frame && counts_key != last_counts_) {
        pending_.counts = lines_json(r);
        last_counts_ = counts_key;
    }
    for (const auto& e : r.events) {
        const std::string line = e.line >= 0 && static_cast<size_t>(e.line) < line_names_.size() ? line_names_[static_cast<size_t>(e.line)]
                                                                                                  : std::to_string(e.line);
        pending_.events.push_back(
            ordered_json{{"line", line}, {"dir", e.in ? "in" : "out"}, {"track", e.track}, {"frame", e.frame},
                         {"time_s", r.time_s}}
                .dump());
        while (pending_.events.size() > static_cast<size_t>(config_.queue_messages)) {
            pending_.events.pop_front();
            ++stats_.dropped;
        }
    }
    if (settings != settings_seen_) {
        settings_seen_ = settings;
        config_json_ = effective_config(file_json_, control_, false);
        pending_.config = config_json_.dump();
    }
    wake_.notify_one();
}

bool MqttSink::send(const std::string& t, const std::string& payload, int qos, bool retain) {
    int mid = 0;
    // Not under mutex_: a QoS 0 publish may be written, and on_publish called, before mosquitto_publish returns.
    const int rc = mosquitto_publish(mosq_, &mid, t.c_str(), static_cast<int>(payload.size()), payload.data(), qos, retain);
    std::lock_guard<std::mutex> lock(mutex_);
    if (rc != MOSQ_ERR_SUCCESS) {
        ++stats_.dropped;
        return false;
    }
    if (!completed_early_.erase(mid)) outstanding_[mid] = qos;
    return true;
}

void MqttSink::flush_pending() {
    Pending p;
    {
        std::lock_guard<std::mutex> lock(mutex_);
        if (resend_retained_) {
            // The broker may have lost its retained messages (a restart without persistence): the last state again.
            if (!pending_.faults && !retained_faults_.empty()) pending_.faults = retained_faults_;
            if (!pending_.counts && !retained_counts_.empty()) pending_.counts = retained_counts_;
            if (!pending_.record && !retained_record_.empty()) pending_.record = retained_record_;
            if (!pending_.config) pending_.config = config_json_.dump();
        }
        const auto unacked = static_cast<int64_t>(outstanding_.size());
        if (unacked >= kMaxUnacked) return;  // the broker is slow: everything waits in its slot
        p.config.swap(pending_.config);
        p.faults.swap(pending_.faults);
        p.counts.swap(pending_.counts);
        p.record.swap(pending_.record);
        const size_t n = std::min<size_t>(pending_.events.size(), static_cast<size_t>(kMaxUnacked - unacked));
        for (size_t i = 0; i < n; ++i) {
            p.events.push_back(std::move(pending_.events.front()));
            pending_.events.pop_front();
        }
    }
    if (resend_retained_) {
        send(topic("state"), "online", 1, true);
        if (config_.discovery) publish_discovery();
        resend_retained_ = false;
    }
    if (p.config) send(topic("config"), *p.config, 1, true);
    if (p.faults) {
        send(topic("faults"), *p.faults, 1, true);
        retained_faults_ = *p.faults;
    }
    if (p.counts) {
        send(topic("counts"), *p.counts, 1, true);
        retained_counts_ = *p.counts;
    }
    for (const auto& e : p.events) send(topic("events"), e, 1, false);
    if (p.record) {
        send(topic("record"), *p.record, 0, true);
        retained_record_ = *p.record;
    }
}

void MqttSink::publish_discovery() {
    // Home Assistant MQTT discovery: one device, entities reading the topics above (retained, so Home
    // Assistant finds them after its own restart).
    const std::string id = config_.sensor_id;
    const ordered_json device{{"identifiers", ordered_json::array({"ranged_" + id})},
                              {"name", "ranged " + id},
                              {"manufacturer", "ranged"},
                              {"model", "camera proximity sensor"},
                              {"sw_version", RANGED_VERSION}};
    auto entity = [&](const std::string& component, const std::string& object, ordered_json body) {
        body["unique_id"] = id + "_" + object;
        body["object_id"] = "ranged_" + id + "_" + object;
        body["availability_topic"] = topic("state");
        body["payload_available"] = "online";
        body["payload_not_available"] = "offline";
        body["device"] = device;
        send(config_.discovery_prefix + "/" + component + "/" + id + "/" + object + "/config", body.dump(), 1, true);
    };
    entity("sensor", "nearest",
           {{"name", "nearest distance"}, {"state_topic", topic("record")}, {"unit_of_measurement", "m"},
            {"device_class", "distance"}, {"state_class", "measurement"},
            {"value_template", "{{ value_json.nearest_m if value_json.nearest_m is not none else 'unknown' }}"}});
    entity("binary_sensor", "fault",
           {{"name", "fault"}, {"state_topic", topic("faults")}, {"device_class", "problem"},
            {"value_template", "{{ 'ON' if value_json.faults else 'OFF' }}"},
            {"json_attributes_topic", topic("faults")}});
    for (const auto& z : zone_names_)
        entity("binary_sensor", "zone_" + z,
               {{"name", "zone " + z},
                {"state_topic", topic("record")},
                {"device_class", "occupancy"},
                {"value_template", "{% set z = value_json.zones | selectattr('name', 'eq', '" + z +
                                       "') | first %}{{ 'ON' if z.alarm else 'OFF' }}"}});
    for (const auto& l : line_names_)
        for (const char* dir : {"in", "out"})
            entity("sensor", "line_" + l + "_" + dir,
                   {{"name", "line " + l + " " + dir},
                    {"state_topic", topic("counts")},
                    {"state_class", "total_increasing"},
                    {"value_template", "{% set l = value_json.lines | selectattr('name', 'eq', '" + l +
                                           "') | first %}{{ l." + dir + " }}"}});
}

void MqttSink::reply(const std::string& command, const ordered_json& request, const std::string& error) {
    ordered_json r{{"command", command}, {"ok", error.empty()}};
    if (request.is_object() && request.contains("id")) r["id"] = request["id"];
    if (!error.empty()) r["error"] = error;
    send(topic("reply"), r.dump(), 1, false);
}

void MqttSink::handle_command(const std::string& t, const std::string& payload) {
    const std::string prefix = topic("cmd/");
    // cmd/# also matches the parent topic cmd itself: not a command.
    if (t.size() <= prefix.size() || t.compare(0, prefix.size(), prefix) != 0) return;
    const std::string command = t.substr(prefix.size());
    ordered_json request = ordered_json::object();
    if (!payload.empty()) {
        request = ordered_json::parse(payload, nullptr, false);
        if (request.is_discarded() || !request.is_object()) {
            log::warn("mqtt: command " + command + ": the payload is not a JSON object; refused");
            reply(command, ordered_json::object(), "the payload must be a JSON object, e.g. {\"distance_m\": 0.8}");
            return;
        }
    }
    if (!config_.write_enable) {
        log::warn("mqtt: command " + command + " refused: writes are disabled ([outputs.mqtt] write_enable = false)");
        reply(command, request, "writes are disabled: [outputs.mqtt] write_enable = false");
        return;
    }
    if (command == "reset_counts") {
        int line = -1;
        if (request.contains("line")) {
            const auto& v = request["line"];
            const auto it = v.is_string() ? std::find(line_names_.begin(), line_names_.end(), v.get<std::string>())
                                          : line_names_.end();
            if (it == line_names_.end()) {
                reply(command, request, "line: expected the name of a configured line");
                return;
            }
            line = static_cast<int>(it - line_names_.begin());
        }
        control_.request_count_reset(line);
        log::info("mqtt: counts reset requested for " + (line < 0 ? std::string("every line") : line_names_[static_cast<size_t>(line)]));
        reply(command, request, "");
        return;
    }
    if (command.rfind("zone/", 0) == 0) {
        const std::string zone = command.substr(5);
        const auto it = std::find(zone_names_.begin(), zone_names_.end(), zone);
        if (it == zone_names_.end()) {
            reply(command, request, "no zone is named \"" + zone + "\"");
            return;
        }
        const size_t k = static_cast<size_t>(it - zone_names_.begin());
        std::optional<double> d, h;
        for (const char* key : {"distance_m", "hysteresis_m"}) {
            if (!request.contains(key)) continue;
            if (!request[key].is_number()) {
                reply(command, request, std::string(key) + ": expected a number in metres");
                return;
            }
            (std::string(key) == "distance_m" ? d : h) = request[key].get<double>();
        }
        if (!d && !h) {
            reply(command, request, "expected distance_m and/or hysteresis_m");
            return;
        }
        ZoneSetting next = control_.zones()[k];
        if (d) next.distance_m = *d;
        if (h) next.hysteresis_m = *h;
        if (const auto why = zone_setting_problem(next)) {
            reply(command, request, *why);
            return;
        }
        // The one checked path: applied at the next frame boundary, logged with its origin, kept as an override.
        control_.set_zone(k, d, h, "mqtt");
        reply(command, request, "");
        return;
    }
    reply(command, request, "unknown command; expected cmd/reset_counts or cmd/zone/NAME");
}

// The callbacks run inside mosquitto_loop, on the client's thread, called from C: nothing may throw out of them.
void MqttSink::on_connect(mosquitto* m, void* self_ptr, int rc) {
    auto* self = static_cast<MqttSink*>(self_ptr);
    try {
        std::string said;
        if (rc != 0) {
            std::string answer = mosquitto_connack_string(rc);
            if (!answer.empty() && answer.back() == '.') answer.pop_back();
            const std::string why = "the broker refused the connection (" + answer + ")" +
                                    (rc == 4 || rc == 5 ? ": check username and password_file" : "");
            {
                std::lock_guard<std::mutex> lock(self->mutex_);
                said = self->note_down(why);
            }
            if (!said.empty()) log::error(said);
            return;
        }
        // QoS 0 and not retained: a command is for now. One sent while the sensor was away is not queued for it by
        // the broker, nor applied hours later at a reconnect.
        const std::string sub = self->topic("cmd/#");
        mosquitto_subscribe(m, nullptr, sub.c_str(), 0);
        {
            std::lock_guard<std::mutex> lock(self->mutex_);
            self->connected_ = true;
            self->connected_at_ = Clock::now();
            self->resend_retained_ = true;
            // QoS 0 messages queued when the connection dropped are gone; QoS 1 ones are sent again (the session).
            for (auto it = self->outstanding_.begin(); it != self->outstanding_.end();)
                it = it->second == 0 ? self->outstanding_.erase(it) : std::next(it);
            self->completed_early_.clear();
            self->last_error_.clear();
            self->said_.clear();
            self->stats_.failed = false;
            self->stats_.why.clear();
        }
        log::info("mqtt: connected to " + self->config_.broker + " as " + self->config_.client_id);
    } catch (const std::exception& e) {
        log::error(std::string("mqtt: on connect: ") + e.what());
    }
}

void MqttSink::on_disconnect(mosquitto*, void* self_ptr, int) {
    auto* self = static_cast<MqttSink*>(self_ptr);
    // Said by run(), once per outage, with the reason.
    std::lock_guard<std::mutex> lock(self->mutex_);
    self->connected_ = false;
    if (self->config_.required && !self->stop_) {
        self->stats_.failed = true;
        if (self->stats_.why.empty()) self->stats_.why = "not connected to " + self->config_.broker;
    }
}

void MqttSink::on_publish(mosquitto*, void* self_ptr, int mid) {
    auto* self = static_cast<MqttSink*>(self_ptr);
    std::lock_guard<std::mutex> lock(self->mutex_);
    if (!self->outstanding_.erase(mid)) self->completed_early_.insert(mid);
    ++self->stats_.written;
}

void MqttSink::on_message(mosquitto*, void* self_ptr, const mosquitto_message* msg) {
    auto* self = static_cast<MqttSink*>(self_ptr);
    if (!msg || !msg->topic || msg->retain) return;  // a retained command is a stale one
    try {
        const std::string payload(static_cast<const char*>(msg->payload), static_cast<size_t>(std::max(0, msg->payloadlen)));
        self->handle_command(msg->topic, payload);
    } catch (const std::exception& e) {
        log::error(std::string("mqtt: command on ") + msg->topic + ": " + e.what());
    }
}

std::string MqttSink::note_down(const std::string& why) {
    last_error_ = why;
    stats_.why = config_.broker + ": " + why;
    if (config_.required) stats_.failed = true;
    if (!said_.insert(why).second) return {};
    return "mqtt: " + config_.broker + ": " + why + "; retrying with backoff";
}

bool MqttSink::connect_once() {
    // Asynchronous: a broker that does not answer never holds this thread (or the exit) in connect(). The host
    // name is still resolved here, blocking: a name that DNS cannot answer holds the thread for the resolver's
    // timeout (a few seconds); give the broker as an address where DNS may be down.
    const int rc = mosquitto_connect_async(mosq_, config_.host.c_str(), config_.port, config_.keepalive_s);
    if (rc == MOSQ_ERR_SUCCESS) return true;
    const int e = errno;
    std::string why = std::string("cannot connect: ") + (rc == MOSQ_ERR_ERRNO ? std::strerror(e) : mosquitto_strerror(rc));
    // A TLS handshake the broker ends may fail here already (the socket connects at once on loopback).
    const bool unreachable = rc == MOSQ_ERR_EAI || (rc == MOSQ_ERR_ERRNO && (e == ECONNREFUSED || e == EHOSTUNREACH ||
                                                                             e == ENETUNREACH || e == ETIMEDOUT));
    if (config_.tls && !unreachable)
        why += kTlsHint;
    std::string said;
    {
        std::lock_guard<std::mutex> lock(mutex_);
        said = note_down(why);
    }
    if (!said.empty()) log::error(said);
    return false;
}

void MqttSink::run() {
    auto backoff = std::chrono::duration_cast<Clock::duration>(kBackoffMin);
    auto next_attempt = Clock::now();
    bool attempt_connected = false;  // this connection got as far as the broker's CONNACK
    for (;;) {
        {
            std::lock_guard<std::mutex> lock(mutex_);
            if (stop_) break;
        }
        if (!socket_open_) {
            if (Clock::now() >= next_attempt) {
                socket_open_ = connect_once();
                attempt_connected = false;
                if (!socket_open_) {
                    next_attempt = Clock::now() + backoff;
                    backoff = std::min<Clock::duration>(backoff * 2, kBackoffMax);
                }
            }
            if (!socket_open_) {
                std::unique_lock<std::mutex> lock(mutex_);
                wake_.wait_until(lock, next_attempt, [&] { return stop_; });
                continue;
            }
        }
        const int rc = mosquitto_loop(mosq_, 50, 1);
        const int e = errno;
        if (rc != MOSQ_ERR_SUCCESS) {
            std::string said;
            {
                std::lock_guard<std::mutex> lock(mutex_);
                const bool refused = last_error_.rfind("the broker refused", 0) == 0;
                attempt_connected = attempt_connected || connected_;
                // A refusal (CONNACK) is followed by the broker closing the connection: the refusal is the reason.
                if (!refused || attempt_connected) {
                    std::string why = attempt_connected ? "connection lost" : "cannot connect";
                    why += std::string(": ") + (rc == MOSQ_ERR_ERRNO ? std::strerror(e) : mosquitto_strerror(rc));
                    // A TLS handshake the broker ends shows as a protocol error or a lost connection.
                    if (config_.tls && !attempt_connected)
                        why += kTlsHint;
                    said = note_down(why);
                }
                connected_ = false;
            }
            if (!said.empty()) log::warn(said);
            mosquitto_disconnect(mosq_);
            socket_open_ = false;
            next_attempt = Clock::now() + backoff;
            backoff = std::min<Clock::duration>(backoff * 2, kBackoffMax);
            continue;
        }
        bool up;
        {
            std::lock_guard<std::mutex> lock(mutex_);
            up = connected_;
            attempt_connected = attempt_connected || up;
            // The backoff starts again only for a connection that held: a broker that takes us and drops us at
            // once (another client with our id) is not hammered.
            if (up && Clock::now() - connected_at_ > std::chrono::seconds(10))
                backoff = std::chrono::duration_cast<Clock::duration>(kBackoffMin);
        }
        if (up) flush_pending();
    }
    // A clean exit says so itself (the last will is for a sensor that dies): state offline, retained.
    bool up;
    {
        std::lock_guard<std::mutex> lock(mutex_);
        up = connected_;
    }
    if (up) {
        flush_pending();
        send(topic("state"), "offline", 1, true);
        const auto deadline = Clock::now() + std::chrono::seconds(2);
        while (Clock::now() < deadline) {
            {
                std::lock_guard<std::mutex> lock(mutex_);
                if (outstanding_.empty()) break;
            }
            if (mosquitto_loop(mosq_, 50, 1) != MOSQ_ERR_SUCCESS) break;
        }
        mosquitto_disconnect(mosq_);
        mosquitto_loop(mosq_, 50, 1);
    }
    // What never reached the broker is counted, not lost silently.
    std::lock_guard<std::mutex> lock(mutex_);
    stats_.dropped += pending_.events.size() + outstanding_.size();
}

void MqttSink::finish() {
    {
        std::lock_guard<std::mutex> lock(mutex_);
        stop_ = true;
    }
    wake_.notify_all();
    if (thread_.joinable()) thread_.join();
}

}  // namespace ranged
