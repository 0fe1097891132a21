// The validated, typed configuration. Built only by load_config(); every field has its unit in its name.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace ranged {

struct PointPx {
    double x = 0;
    double y = 0;
    friend bool operator==(const PointPx& a, const PointPx& b) { return a.x == b.x && a.y == b.y; }
    friend bool operator!=(const PointPx& a, const PointPx& b) { return !(a == b); }
};

struct CameraConfig {
    std::string source;
    std::string calibration;  // absolute path, empty when focal_px is used or nothing is set
    std::optional<double> focal_px;
    double fps = 30.0;
    long max_image_px = 16777216;
};

struct StereoConfig {
    std::string left, right, source;
    std::string calibration;
    double fps = 30.0;
    long max_image_px = 16777216;
    std::string matcher = "bm";
    int num_disparities = 96;
    int min_disparity = 0;
    int block_size = 15;
    std::string prefilter_type = "xsobel";
    int prefilter_size = 9;
    int prefilter_cap = 31;
    int uniqueness_ratio = 15;
    int texture_threshold = 10;
    int speckle_window_px = 100;
    int speckle_range = 32;
    // needed: each region searched over the depths its outputs need (a zone at half resolution, refined near
    // its thresholds); full: every region at full resolution over the configured window.
    std::string search = "needed";
    int threads = 1;  // the matcher's threads (bands of rows); the frame loop's other work stays on its thread
};

enum class Dimension { Width, Height, Max };
enum class DetectMethod { Hsv, Difference, Marker, Edges };
enum class ObjectShape { Any, Rectangle, Ellipse };
// As the config, the state folder and the web page write them; *_named reads the same names back.
inline const char* method_name(DetectMethod m) {
    return m == DetectMethod::Difference ? "difference"
           : m == DetectMethod::Marker   ? "marker"
           : m == DetectMethod::Edges    ? "edges"
                                         : "hsv";
}
inline std::optional<DetectMethod> method_named(const std::string& s) {
    for (DetectMethod m : {DetectMethod::Hsv, DetectMethod::Difference, DetectMethod::Marker, DetectMethod::Edges})
        if (s == method_name(m)) return m;
    return std::nullopt;
}
inline const char* shape_name(ObjectShape s) {
    return s == ObjectShape::Rectangle ? "rectangle" : s == ObjectShape::Ellipse ? "ellipse" : "any";
}
inline std::optional<ObjectShape> shape_named(const std::string& s) {
    for (ObjectShape o : {ObjectShape::Any, ObjectShape::Rectangle, ObjectShape::Ellipse})
        if (s == shape_name(o)) return o;
    return std::nullopt;
}

struct ObjectClass {
    std::string name;
    DetectMethod method = DetectMethod::Hsv;
    std::array<int, 3> hsv_min{0, 0, 0};
    std::array<int, 3> hsv_max{179, 255, 255};
    std::vector<std::array<int, 6>> extra_ranges;  // hsv_ranges: more [h, s, v min, h, s, v max], OR-ed
    int channel = 2;  // BGR index for method difference: 0 blue, 1 green, 2 red
    std::string marker_dictionary = "4x4_50";  // method marker: OpenCV's predefined dictionary, DICT_ lower-cased
    std::optional<int> marker_id;              // method marker: unset, every marker of the dictionary
    double size_m = 0;
    Dimension dimension = Dimension::Width;
    // The object's other side (its aspect is then known): tells which side of a turned outline size_m is.
    std::optional<double> other_size_m;
    // Stereo: the farthest distance at which the class is ranged (its box searched no farther); unset: the
    // whole configured window.
    std::optional<double> max_distance_m;
    // The outline's expected shape: a blob of the class's colour but not its shape is split along strong edges
    // inside it or rejected, never measured as the class.
    ObjectShape shape = ObjectShape::Any;
    std::vector<PointPx> region_px;  // empty: the whole image
    int min_area_px = 40;
    int max_area_px = 100000000;
    int max_count = 4;
    int filter_frames = 3;
};

enum class ZoneKind { Warn, Stop };
enum class ZoneSource { Objects, Stereo };

struct ZoneConfig {
    std::string name;
    ZoneKind kind = ZoneKind::Stop;
    double distance_m = 0;
    double hysteresis_m = 0.05;
    int on_delay_frames = 2;
    int on_delay_ms = 0;
    int hold_ms = 0;
    bool latch = false;
    std::vector<std::string> objects;  // empty: every class
    ZoneSource source = ZoneSource::Objects;
    std::vector<PointPx> region_px;  // empty: the whole image
    int min_area_px = 400;
    std::optional<int> gpio_line;
};

struct FaultConfig {
    int stale_ms = 500;
    std::optional<int> overrun_ms;  // unset: the frame period, for live cameras only
    int overrun_frames = 3;
    int frozen_frames = 30;
    int dark_level = 12;
    double saturated_fraction = 0.6;
};

struct LineConfig {
    std::string name;
    PointPx from_px, to_px;
    double hysteresis_px = 4;
};

struct MotionConfig {
    bool enabled = false;
    int history = 500;
    double var_threshold = 16;
    double learning_rate = -1;
    bool detect_shadows = true;
    double scale = 0.5;
    int min_area_px = 400;
    bool anchor_bottom = false;
    int confirm_frames = 2;
    int max_missed_frames = 5;
};

struct SerialConfig {
    std::string device;
    int baud = 115200;
    char parity = 'N';  // N, E, O
    int stop_bits = 1;
    std::string format = "ascii";
    int interval_ms = 0;
    int queue_lines = 16;
};

struct ModbusConfig {
    std::string tcp;  // HOST:PORT, empty: off
    int max_clients = 8;
    int idle_timeout_ms = 60000;
    std::string rtu;  // device, empty: off
    int baud = 19200;
    char parity = 'E';
    int stop_bits = 1;
    bool rs485 = true;
    int unit_id = 1;
    bool write_enable = false;
};

// [outputs.http]: docs/http.md.
struct HttpConfig {
    std::string listen;  // HOST:PORT
    bool write_enable = false;
    std::string token_file;
    double view_fps = 5;
    int view_width_px = 640;
};

// [outputs.mqtt]: docs/mqtt.md.
struct MqttConfig {
    std::string broker;  // as written: mqtt://HOST[:PORT] or mqtts://
    bool tls = false;
    std::string host;
    int port = 1883;
    std::string sensor_id;  // the topic level: ranged/SENSOR_ID/...
    std::string client_id;
    std::string username;
    std::string password_file, ca_file, cert_file, key_file;
    int keepalive_s = 30;
    double record_interval_s = 1.0;
    int queue_messages = 1000;
    bool write_enable = false;
    bool required = false;
    bool discovery = false;
    std::string discovery_prefix = "homeassistant";
};

struct GpioConfig {
    std::string chip = "gpiochip0";
    std::optional<int> fault_line;
    std::optional<int> heartbeat_line;
    bool active_low = false;
    std::optional<int> reset_line;
    std::optional<int> count_reset_line;
    int debounce_ms = 50;
};

struct StateConfig {
    std::string path;  // empty: no state kept
    double save_interval_s = 5.0;
};

struct Config {
    std::string file;  // the config file, absolute
    std::optional<CameraConfig> camera;
    std::optional<StereoConfig> stereo;
    std::vector<ObjectClass> objects;
    std::vector<ZoneConfig> zones;
    FaultConfig faults;
    MotionConfig motion;
    std::vector<LineConfig> lines;
    std::optional<SerialConfig> serial;
    std::optional<ModbusConfig> modbus;
    std::optional<GpioConfig> gpio;
    std::optional<MqttConfig> mqtt;
    std::optional<HttpConfig> http;
    std::optional<std::string> jsonl_path;
    // [outputs.jsonl] rotation, also for --jsonl PATH (the schema's defaults when the table is absent).
    double jsonl_max_size_mb = 0;
    int jsonl_max_files = 1;
    StateConfig state;
    std::map<std::string, int> key_lines;  // "camera.calibration" -> its line, for problems found later

    int line_of(const std::string& key) const {
        auto it = key_lines.find(key);
        return it == key_lines.end() ? 0 : it->second;
    }
};

// One problem found in a config: printed as FILE:LINE: key: message.
struct ConfigProblem {
    std::string file;
    int line = 0;  // 0 when the problem has no single line (a missing table)
    std::string key;
    std::string message;
    bool in_referenced_file = false;  // the problem is in a file the config names (a calibration), not the config
    // A warning does not refuse the config: what start-up runs with as a fault (a calibration not made yet, a
    // camera not there now) or a setting that is allowed but likely a mistake (a warn zone inside its stop zone).
    bool warning = false;

    std::string format() const;
};

struct LoadResult {
    Config config;
    std::vector<ConfigProblem> problems;  // errors and warnings; no error: the config is valid
    bool ok() const {
        for (const auto& p : problems)
            if (!p.warning) return false;
        return true;
    }
};

// Parses and validates FILE against the schema; collects every problem rather than stopping at the first.
// Reads a config file as both checkers do: a regular file of at most the schema's limits.config_bytes,
// opened without blocking (a FIFO is refused, not waited on). False with error saying why.
bool read_config_file(const std::string& path, std::string& text, std::string& error);
LoadResult load_config(const std::string& path);

// Same, from text (tests); `name` is the file name used in problems and for relative paths.
LoadResult load_config_text(const std::string& text, const std::string& name);

// The config file's keys as JSON text (TOML tables as objects, [[x]] as arrays), for outputs that publish the
// config (MQTT); "{}" when it cannot be read (it was read and checked at start, so that is a race only).
std::string config_file_as_json(const std::string& path);

// The schema the daemon was built with (firmware/schema/config.json), as JSON text.
const char* config_schema_json();

}  // namespace ranged
