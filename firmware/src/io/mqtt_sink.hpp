// MQTT: the sensor reports to a broker for dashboards and SCADA (docs/mqtt.md), through libmosquitto.
//
// The frame loop only hands over what changed (a few string copies under a lock); the client runs on its own
// thread: connecting, TLS, reconnecting with backoff, publishing, and taking commands. A broker that is down
// or slow costs the frame loop nothing: the record, faults, counts and config wait in one slot each (a newer
// one replaces the older: counts are cumulative), crossing events in a bounded queue (the oldest dropped and
// counted). On every (re)connect the retained state is published again, so a subscriber always has it.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/control.hpp"
#include "config/config.hpp"
#include "io/sink.hpp"

struct mosquitto;
struct mosquitto_message;

namespace ranged {

class MqttSink : public Sink {
public:
    // Reads the password file and checks the TLS files at start-up (StartupError naming the file); connects in
    // the background. `config_json`: the effective config, published retained on .../config.
    MqttSink(const MqttConfig& config, ControlState& control, std::vector<std::string> zone_names,
             std::vector<std::string> line_names, nlohmann::ordered_json config_json);
    ~MqttSink() override;
    std::string name() const override { return "mqtt"; }
    void publish(const Report& report) override;
    void publish_idle(const Report& report) override;
    void finish() override;
    SinkStats stats() const override;
    std::string describe() const;

private:
    struct Pending {
        std::optional<std::string> record, faults, counts, config;
        std::deque<std::string> events;
    };

    void run();
    bool connect_once();
    void flush_pending();
    bool send(const std::string& topic, const std::string& payload, int qos, bool retain);
    void publish_discovery();
    void handle_command(const std::string& topic, const std::string& payload);
    void reply(const std::string& command, const nlohmann::ordered_json& request, const std::string& error);
    std::string topic(const std::string& leaf) const { return "ranged/" + config_.sensor_id + "/" + leaf; }
    void stage(const Report& report, bool force_record);
    // Notes why the broker is not connected; logs it the first time in this outage (call with mutex_ held).
    // Returns the line to log (empty: said already in this outage); the caller logs it after unlocking.
    std::string note_down(const std::string& why);

    static void on_connect(mosquitto*, void* self, int rc);
    static void on_disconnect(mosquitto*, void* self, int rc);
    static void on_publish(mosquitto*, void* self, int mid);
    static void on_message(mosquitto*, void* self, const mosquitto_message* msg);

    MqttConfig config_;
    ControlState& control_;
    std::vector<std::string> zone_names_, line_names_;
    nlohmann::ordered_json config_json_;
    nlohmann::ordered_json file_json_;  // the config file as JSON, as read: the effective one is made from it
    std::string password_;
    mosquitto* mosq_ = nullptr;

    // Frame-loop side: what the last staged record said, to publish on change.
    std::string last_state_key_, last_faults_, last_counts_;
    std::chrono::steady_clock::time_point last_record_at_{};
    uint64_t settings_seen_ = 0;  // ControlState::settings_changes() as config_json_ shows it

    mutable std::mutex mutex_;
    std::condition_variable wake_;
    Pending pending_;
    bool stop_ = false;
    SinkStats stats_;
    uint64_t replaced_ = 0;  // slot messages replaced by newer ones before they could be sent
    // Client-thread side.
    bool connected_ = false;
    bool socket_open_ = false;
    bool resend_retained_ = false;
    std::string last_error_;         // the latest reason the broker is not connected (the fault's cause)
    std::set<std::string> said_;     // reasons logged in this outage: each said once, however they alternate
    // Handed to libmosquitto, not yet written (QoS 0) or acknowledged (QoS 1): mid -> QoS. A QoS 0 publish may
    // complete inside mosquitto_publish, before its mid is known here: such mids wait in completed_early_.
    std::map<int, int> outstanding_;
    std::set<int> completed_early_;
    std::chrono::steady_clock::time_point connected_at_{};
    std::string retained_faults_, retained_counts_, retained_record_;
    std::thread thread_;
};

}  // namespace ranged
