// The web page and its JSON API (docs/http.md).
#include "io/http_sink.hpp"

#include <httplib.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <sstream>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "common/clock.hpp"
#include "common/faults.hpp"
#include "common/log.hpp"
#include "common/startup_error.hpp"
#include "common/text.hpp"
#include "common/secret_file.hpp"
#include "io/effective_config.hpp"
#include "io/record_format.hpp"
#include "io/register_map.hpp"
#include "net/endpoint.hpp"
#include "io/http_writes.hpp"
#include "vision/class_proposal.hpp"

namespace ranged {

const char* http_page_html();  // generated from firmware/web/index.html

namespace {

using nlohmann::ordered_json;
constexpr int64_t kViewerIdleNs = 2'000'000'000;  // a viewer that has not asked for 2 s is gone
constexpr size_t kMaxBodyBytes = 16 * 1024;       // a zone write is a few dozen bytes
constexpr size_t kHistorySamples = 1200;          // 10 minutes at 2 a second
constexpr size_t kMaxTaughtClasses = 16;          // the config's classes and the taught ones together

std::string read_token(const std::string& path) {
    const auto token = read_secret_file(path);
    if (!token) throw StartupError("outputs.http.token_file: " + path + ": cannot read the access token");
    if (token->size() < 16)
        throw StartupError("outputs.http.token_file: " + path + ": the token is " + std::to_string(token->size()) +
                           " characters; at least 16 are needed (make one: head -c 24 /dev/urandom | base64)");
    return *token;
}

// Compares without stopping at the first difference, so the time taken says nothing of the token's characters.
bool same_secret(const std::string& given, const std::string& token) {
    if (token.empty()) return false;
    unsigned diff = given.size() == token.size() ? 0u : 1u;
    for (size_t i = 0; i < token.size(); ++i)
        diff |= static_cast<unsigned char>((i < given.size() ? given[i] : '\0') ^ token[i]);
    return diff == 0;
}

void json_reply(httplib::Response& res, int status, const ordered_json& body) {
    res.status = status;
    res.set_content(body.dump(), "application/json");
}

bool is_loopback(const std::string& host) {
    return host == "127.0.0.1" || host == "::1" || host == "localhost" || host.rfind("127.", 0) == 0;
}

}  // namespace

HttpSink::HttpSink(const HttpConfig& http, const Config& config, ControlState& control,
                   nlohmann::ordered_json config_json)
    : http_(http), config_(config), control_(control), config_json_(std::move(config_json)), start_ns_(monotonic_ns()) {
    if (!http_.token_file.empty()) token_ = read_token(http_.token_file);
    if (!config.stereo) {
        no_depth_why_ = "a single camera has no depth: the depth view needs [stereo]";
    } else {
        StereoCalibration cal;
        std::string why;
        if (config.stereo->calibration.empty() || !load_stereo_calibration(config.stereo->calibration, cal, why))
            no_depth_why_ = "no stereo calibration loaded" + (why.empty() ? std::string() : ": " + why);
        else {
            // Blue at twice the farthest stereo zone's distance, 5 m at least: the zones' depths stand out.
            double far_m = 0;
            for (const auto& z : config.zones)
                if (z.source == ZoneSource::Stereo) far_m = std::max(far_m, 2 * z.distance_m);
            depth_ = std::make_unique<DepthView>(*config.stereo, cal, std::max(far_m, 5.0));
        }
    }
    std::string error;
    const auto ep = parse_endpoint(http_.listen, error);
    if (!ep) throw StartupError("outputs.http.listen: " + error);
    server_ = std::make_unique<httplib::Server>();
    // Bounded resources whatever the clients do: a worker pool, short timeouts for idle and slow clients,
    // small bodies. A connection holds a worker until its request comes or the 1 s read timeout: with 64
    // workers, 200 connections that never speak delay a real request by about 3 s, and never the frame loop.
    server_->new_task_queue = [] { return new httplib::ThreadPool(64); };
    server_->set_read_timeout(1, 0);
    server_->set_write_timeout(2, 0);
    server_->set_keep_alive_timeout(1);
    server_->set_keep_alive_max_count(100);
    server_->set_payload_max_length(kMaxBodyBytes);
    routes();
    if (!server_->bind_to_port(ep->host, ep->port))
        throw StartupError("outputs.http.listen: cannot listen on " + http_.listen + ": " + std::strerror(errno));
    bound_ = http_.listen;
    if (!is_loopback(ep->host))
        log::warn("http: serving beyond loopback on " + bound_ +
                  ": anyone who reaches this address sees the camera's image" +
                  (http_.write_enable ? "; writes need the token" : "; writes are off"));
    server_thread_ = std::thread([this] { server_->listen_after_bind(); });
    encoder_thread_ = std::thread([this] { encoder(); });
}

HttpSink::~HttpSink() { finish(); }

std::string HttpSink::describe() const {
    return "http: the page on http://" + bound_ + "/" + (http_.write_enable ? " (writes with the token)" : " (read only)");
}

SinkStats HttpSink::stats() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return stats_;
}

void HttpSink::publish(const Report& report) {
    const int64_t now = monotonic_ns();
    auto shared = std::make_shared<Report>(report);
    shared->image.release();  // the record alone; the frame is copied only for a viewer, below
    std::lock_guard<std::mutex> lock(mutex_);
    latest_ = shared;
    ++stats_.written;
    if (!report.image.empty()) image_size_ = report.image.size();
    if (report.time_s - last_sample_t_ >= 0.5 || report.time_s < last_sample_t_) {
        uint32_t in = 0, out = 0;
        for (const auto& l : report.lines) in += l.in, out += l.out;
        history_.push_back({report.time_s, report.nearest_m, in, out});
        if (history_.size() > kHistorySamples) history_.pop_front();
        last_sample_t_ = report.time_s;
    }
    const bool watched = now - last_view_request_ns_ < kViewerIdleNs;
    const bool depth_watched = depth_ && now - last_depth_request_ns_ < kViewerIdleNs;
    const int64_t period_ns = static_cast<int64_t>(1e9 / http_.view_fps);
    if (watched && !report.image.empty() && now - last_capture_ns_ >= period_ns) {
        // One copy per view frame (0.3 MB at 640x480), so the capture's buffers are never held by the web.
        to_encode_image_ = report.image.clone();
        to_encode_right_ = depth_watched && !report.right.empty() ? report.right.clone() : cv::Mat();
        to_encode_ = shared;
        last_capture_ns_ = now;
        frame_cv_.notify_one();
    }
}

void HttpSink::publish_idle(const Report& report) {
    auto shared = std::make_shared<Report>(report);
    shared->image.release();
    std::lock_guard<std::mutex> lock(mutex_);
    // No frames: the faults are the news; the last record's frame stays what the view shows.
    latest_ = shared;
}

void HttpSink::finish() {
    {
        std::lock_guard<std::mutex> lock(mutex_);
        if (stopping_) return;
        stopping_ = true;
    }
    frame_cv_.notify_all();
    jpeg_cv_.notify_all();
    if (server_) server_->stop();
    if (server_thread_.joinable()) server_thread_.join();
    if (encoder_thread_.joinable()) encoder_thread_.join();
}

void HttpSink::encoder() {
    for (;;) {
        std::shared_ptr<const Report> r;
        cv::Mat image, right;
        {
            std::unique_lock<std::mutex> lock(mutex_);
            frame_cv_.wait(lock, [&] { return stopping_ || to_encode_; });
            if (stopping_) return;
            r.swap(to_encode_);
            image = std::move(to_encode_image_);
            right = std::move(to_encode_right_);
            to_encode_image_ = to_encode_right_ = cv::Mat();
        }
        if (!right.empty()) {
            // The depth view, only while someone has asked for it: its own match of the whole pair, here.
            cv::Mat depth = depth_->render(image, right, image.size());
            if (!depth.empty()) {
                auto d = std::make_shared<const std::vector<uint8_t>>(draw_and_encode(depth, *r, true));
                std::lock_guard<std::mutex> lock(mutex_);
                depth_jpeg_ = d;
                ++depth_seq_;
            }
        }
        auto jpeg = std::make_shared<const std::vector<uint8_t>>(draw_and_encode(image, *r, false));
        ++frames_encoded_;
        {
            std::lock_guard<std::mutex> lock(mutex_);
            jpeg_ = jpeg;
            jpeg_frame_ = r->frame;
            jpeg_arrival_ns_ = r->arrival_ns;
            last_image_ = image;
            ++jpeg_seq_;
        }
        jpeg_cv_.notify_all();
    }
}

std::vector<uint8_t> HttpSink::draw_and_encode(const cv::Mat& image, const Report& r, bool depth) const {
    cv::Mat view;
    const double scale = static_cast<double>(http_.view_width_px) / image.cols;
    cv::resize(image, view, cv::Size(), scale, scale, scale < 1 ? cv::INTER_AREA : cv::INTER_LINEAR);
    auto P = [&](double x, double y) { return cv::Point(static_cast<int>(x * scale), static_cast<int>(y * scale)); };
    const double font = std::max(0.4, 0.5 * view.cols / 640.0);
    const cv::Scalar green(60, 200, 60), red(40, 40, 230), orange(0, 160, 255), white(255, 255, 255);
    const bool faulted = r.faults != 0;
    // Zones: their polygon in effect (the whole image when none), coloured by state.
    const auto zone_settings = control_.zones();
    for (size_t i = 0; i < r.zones.size() && i < zone_settings.size(); ++i) {
        const auto& z = r.zones[i];
        std::vector<cv::Point> poly;
        for (const auto& p : zone_settings[i].region_px) poly.push_back(P(p.x, p.y));
        if (poly.empty()) poly = {P(2, 2), P(image.cols - 3, 2), P(image.cols - 3, image.rows - 3), P(2, image.rows - 3)};
        const cv::Scalar c = faulted ? orange : z.alarm ? red : green;
        cv::polylines(view, poly, true, c, 2);
        const std::string label = z.name + ": " + (faulted ? "fault" : z.alarm ? "ALARM" : "clear") + " < " +
                                  fixed(zone_settings[i].distance_m, 2) + " m";
        cv::putText(view, label, poly[0] + cv::Point(4, static_cast<int>(18 + 18 * i)), cv::FONT_HERSHEY_SIMPLEX, font, c, 2);
    }
    // Objects: box, class, id and distance. Two classes that find one object (a class taught over a colour
    // another has) get their labels stacked, not printed over each other.
    std::vector<cv::Point> labels;
    const int label_h = static_cast<int>(22 * font / 0.5);
    for (const auto& o : r.objects) {
        const cv::Rect b(P(o.bbox.x, o.bbox.y), P(o.bbox.x + o.bbox.width, o.bbox.y + o.bbox.height));
        cv::rectangle(view, b, cv::Scalar(255, 200, 0), 2);
        const std::string label = o.class_name + " #" + std::to_string(o.id) +
                                  (o.distance_m ? " " + fixed(*o.distance_m, 2) + " m" : std::string());
        cv::Point at = b.tl() + cv::Point(0, -4);
        for (bool moved = true; moved;) {
            moved = false;
            for (const auto& q : labels)
                if (std::abs(q.x - at.x) < 120 && std::abs(q.y - at.y) < label_h) at.y = q.y - label_h, moved = true;
        }
        labels.push_back(at);
        cv::putText(view, label, at, cv::FONT_HERSHEY_SIMPLEX, font, cv::Scalar(255, 200, 0), 2);
    }
    // Counting lines with their counts and the last crossing.
    const auto line_settings = control_.lines();
    for (size_t i = 0; i < r.lines.size() && i < line_settings.size(); ++i) {
        const auto& lc = line_settings[i];
        const cv::Point a = P(lc.from_px.x, lc.from_px.y), b = P(lc.to_px.x, lc.to_px.y);
        cv::line(view, a, b, cv::Scalar(255, 0, 255), 2);
        std::string label = lc.name + " in " + std::to_string(r.lines[i].in) + " out " + std::to_string(r.lines[i].out);
        if (r.last_event && r.last_event->line == static_cast<int>(i))
            label += " (last: " + std::string(r.last_event->in ? "in" : "out") + " at frame " +
                     std::to_string(r.last_event->frame) + ")";
        // Kept inside the view: a horizontal line's midpoint leaves half the width, less than its label needs.
        cv::Point at = (a + b) / 2 + cv::Point(4, -6);
        const int text_w = cv::getTextSize(label, cv::FONT_HERSHEY_SIMPLEX, font, 2, nullptr).width;
        at.x = std::max(2, std::min(at.x, view.cols - text_w - 2));
        cv::putText(view, label, at, cv::FONT_HERSHEY_SIMPLEX, font, cv::Scalar(255, 0, 255), 2);
    }
    // A fault banner with each fault's cause.
    if (faulted) {
        std::vector<std::string> lines;
        for (const auto& info : kFaultTable)
            if (r.faults & fault_bit(info.fault)) lines.push_back(std::string(info.code) + ": " + cause_of(r.fault_causes, info.fault));
        const int h = static_cast<int>(22 * lines.size() + 8);
        cv::rectangle(view, cv::Rect(0, 0, view.cols, h), red, cv::FILLED);
        for (size_t k = 0; k < lines.size(); ++k)
            cv::putText(view, "FAULT " + lines[k], cv::Point(6, static_cast<int>(20 + 22 * k)), cv::FONT_HERSHEY_SIMPLEX, font,
                        white, 1);
    }
    std::string footer = "frame " + std::to_string(r.frame);
    if (depth)
        footer += "  depth: red " + fixed(depth_->near_m(), 2) + " m to blue " + fixed(depth_->far_m(), 1) +
                  " m and farther, black no match";
    cv::putText(view, footer, cv::Point(6, view.rows - 8), cv::FONT_HERSHEY_SIMPLEX, font, white, 1);
    std::vector<uint8_t> out;
    cv::imencode(".jpg", view, out, {cv::IMWRITE_JPEG_QUALITY, 80});
    return out;
}

bool HttpSink::authorized(const httplib::Request& req, httplib::Response& res) const {
    auto refuse = [&](const std::string& why) {
        ++refused_;
        log::warn("http: refused " + req.method + " " + req.path + " from " + req.remote_addr + ": " + why);
        json_reply(res, 403, {{"error", why}});
        return false;
    };
    if (!http_.write_enable) return refuse("writes are disabled: [outputs.http] write_enable = false");
    const std::string auth = req.get_header_value("Authorization");
    if (auth.rfind("Bearer ", 0) != 0 || !same_secret(auth.substr(7), token_))
        return refuse("no valid access token (Authorization: Bearer TOKEN)");
    // A page of another site must not write through a technician's browser: its Origin is not this server's.
    const std::string origin = req.get_header_value("Origin");
    if (!origin.empty() && origin != "http://" + req.get_header_value("Host"))
        return refuse("Origin " + origin + " is not this page's");
    return true;
}

void HttpSink::routes() {
    auto& s = *server_;
    // Writes are decided before routing: without write_enable, the token and a matching Origin, nothing a
    // POST names is looked at.
    s.set_pre_routing_handler([this](const httplib::Request& req, httplib::Response& res) {
        ++requests_;
        if (req.method == "GET" || req.method == "HEAD") return httplib::Server::HandlerResponse::Unhandled;
        return authorized(req, res) ? httplib::Server::HandlerResponse::Unhandled
                                    : httplib::Server::HandlerResponse::Handled;
    });
    s.Get("/", [](const httplib::Request&, httplib::Response& res) {
        res.set_header("Cache-Control", "no-store");
        res.set_header("Content-Security-Policy", "default-src 'self'; img-src 'self' blob:; style-src 'self' 'unsafe-inline'; "
                                                  "script-src 'self' 'unsafe-inline'");
        res.set_content(http_page_html(), "text/html; charset=utf-8");
    });
    s.Get("/api/record", [this](const httplib::Request&, httplib::Response& res) {
        std::shared_ptr<const Report> r;
        {
            std::lock_guard<std::mutex> lock(mutex_);
            r = latest_;
        }
        if (!r) return json_reply(res, 503, {{"error", "no frame processed yet"}});
        res.set_content(format_json_record(*r), "application/json");
    });
    s.Get("/api/status", [this](const httplib::Request&, httplib::Response& res) {
        std::shared_ptr<const Report> r;
        {
            std::lock_guard<std::mutex> lock(mutex_);
            r = latest_;
        }
        ordered_json faults = ordered_json::array(), causes = ordered_json::object();
        if (r)
            for (const auto& info : kFaultTable)
                if (r->faults & fault_bit(info.fault)) {
                    faults.push_back(info.code);
                    causes[info.code] = cause_of(r->fault_causes, info.fault);
                }
        json_reply(res, 200,
                   {{"version", RANGED_VERSION},
                    {"frames_processed", r ? r->frames_processed : 0},
                    {"frame", r ? r->frame : -1},
                    {"faults", faults},
                    {"fault_causes", causes},
                    {"uptime_s", static_cast<double>(monotonic_ns() - start_ns_) / 1e9},
                    {"write_enable", http_.write_enable},
                    {"image_size", {image_size().width, image_size().height}},
                    {"depth_view", depth_ != nullptr},
                    {"view_width_px", http_.view_width_px},
                    {"view_frames_encoded", frames_encoded_.load()},
                    {"requests", requests_.load()},
                    {"refused", refused_.load()}});
    });
    s.Get("/api/config", [this](const httplib::Request&, httplib::Response& res) {
        json_reply(res, 200, effective_config(config_json_, control_, true));
    });
    s.Get("/api/registers", [](const httplib::Request&, httplib::Response& res) {
        res.set_content(register_map_json(), "application/json");
    });
    s.Get("/api/history", [this](const httplib::Request&, httplib::Response& res) {
        ordered_json samples = ordered_json::array();
        {
            std::lock_guard<std::mutex> lock(mutex_);
            for (const auto& h : history_)
                samples.push_back({h.t_s, h.nearest_m ? ordered_json(*h.nearest_m) : ordered_json(nullptr), h.in, h.out});
        }
        ordered_json zones = ordered_json::array();
        for (const auto& z : control_.zones()) zones.push_back({{"name", z.name}, {"distance_m", z.distance_m}});
        json_reply(res, 200, {{"columns", {"time_s", "nearest_m", "in", "out"}}, {"samples", samples}, {"zones", zones}});
    });
    s.Get("/api/frame.jpg", [this](const httplib::Request& req, httplib::Response& res) {
        const bool depth = req.has_param("depth") && req.get_param_value("depth") != "0";
        if (depth && !depth_) return json_reply(res, 409, {{"error", no_depth_why_}});
        std::shared_ptr<const std::vector<uint8_t>> jpeg;
        int64_t frame = -1, arrival_ns = 0;
        {
            std::unique_lock<std::mutex> lock(mutex_);
            last_view_request_ns_ = monotonic_ns();
            if (depth) last_depth_request_ns_ = last_view_request_ns_;
            const uint64_t seq = depth ? depth_seq_ : jpeg_seq_;
            // A newer view than the last one asked for, or the first: the frame loop makes it within a period.
            jpeg_cv_.wait_for(lock, std::chrono::seconds(2),
                              [&] { return stopping_ || (depth ? depth_seq_ : jpeg_seq_) > seq; });
            jpeg = depth ? depth_jpeg_ : jpeg_;
            frame = jpeg_frame_;
            arrival_ns = jpeg_arrival_ns_;
        }
        if (!jpeg) return json_reply(res, 503, {{"error", "no frame to show yet (no frame processed in 2 s)"}});
        res.set_header("Cache-Control", "no-store");
        // Which frame this is and when the camera delivered it (CLOCK_MONOTONIC ns): a client on the board
        // measures the view's latency from it (make bench).
        res.set_header("X-Frame", std::to_string(frame));
        res.set_header("X-Frame-Arrival-Ns", std::to_string(arrival_ns));
        res.set_content(std::string(jpeg->begin(), jpeg->end()), "image/jpeg");
    });
    s.Post(R"(/api/zones/([A-Za-z0-9_-]+))", [this](const httplib::Request& req, httplib::Response& res) { post_zone(req, res); });
    s.Post(R"(/api/lines/([A-Za-z0-9_-]+))", [this](const httplib::Request& req, httplib::Response& res) { post_line(req, res); });
    s.Post("/api/camera", [this](const httplib::Request& req, httplib::Response& res) { post_camera(req, res); });
    s.Post("/api/propose", [this](const httplib::Request& req, httplib::Response& res) { post_propose(req, res); });
    s.Post(R"(/api/objects/([A-Za-z0-9_-]+))", [this](const httplib::Request& req, httplib::Response& res) { post_object(req, res); });
    s.set_error_handler([](const httplib::Request&, httplib::Response& res) {
        if (res.body.empty()) {
            const std::string what = res.status == 404   ? "no such page or API"
                                     : res.status == 413 ? "request body too large"
                                                         : "request refused";
            json_reply(res, res.status, {{"error", what}});
        }
    });
}

namespace {
ordered_json rect_json(const cv::Rect& r) { return ordered_json::array({r.x, r.y, r.width, r.height}); }
void refuse(httplib::Response& res, const WriteRefusal& r) { json_reply(res, r.status, {{"error", r.message}}); }
}  // namespace

cv::Size HttpSink::image_size() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return image_size_;
}

cv::Mat HttpSink::fresh_image() {
    std::unique_lock<std::mutex> lock(mutex_);
    // Asking is watching: the frame loop copies the next frame for the encoder, which keeps it.
    last_view_request_ns_ = monotonic_ns();
    const uint64_t seq = jpeg_seq_;
    jpeg_cv_.wait_for(lock, std::chrono::seconds(2), [&] { return stopping_ || jpeg_seq_ > seq; });
    return jpeg_seq_ > seq ? last_image_.clone() : cv::Mat();
}

void HttpSink::post_zone(const httplib::Request& req, httplib::Response& res) {
    const std::string name = req.matches[1];
    const auto it = std::find_if(config_.zones.begin(), config_.zones.end(), [&](const ZoneConfig& z) { return z.name == name; });
    if (it == config_.zones.end()) return json_reply(res, 404, {{"error", "no zone is named \"" + name + "\""}});
    const size_t k = static_cast<size_t>(it - config_.zones.begin());
    ZoneSetting next = control_.zones().at(k);
    ZoneWrite w;
    if (auto r = read_zone_write(req.body, next, image_size(), w)) return refuse(res, *r);
    // The one checked path: applied at the next frame boundary, logged with who, kept as an override.
    const std::string who = "http (" + req.remote_addr + ")";
    if (w.distance_m || w.hysteresis_m) control_.set_zone(k, w.distance_m, w.hysteresis_m, who);
    if (w.region_px) control_.set_zone_region(k, *w.region_px, who), next.region_px = *w.region_px;
    if (w.distance_m) next.distance_m = *w.distance_m;
    if (w.hysteresis_m) next.hysteresis_m = *w.hysteresis_m;
    ordered_json pts = ordered_json::array();
    for (const auto& p : next.region_px) pts.push_back({p.x, p.y});
    json_reply(res, 200, {{"ok", true}, {"zone", name}, {"distance_m", next.distance_m}, {"hysteresis_m", next.hysteresis_m},
                          {"region_px", pts}});
}

void HttpSink::post_line(const httplib::Request& req, httplib::Response& res) {
    const std::string name = req.matches[1];
    const auto it = std::find_if(config_.lines.begin(), config_.lines.end(), [&](const LineConfig& l) { return l.name == name; });
    if (it == config_.lines.end()) return json_reply(res, 404, {{"error", "no line is named \"" + name + "\""}});
    const size_t k = static_cast<size_t>(it - config_.lines.begin());
    LineWrite w;
    if (auto r = read_line_write(req.body, image_size(), w)) return refuse(res, *r);
    control_.set_line(k, w.from_px, w.to_px, "http (" + req.remote_addr + ")");
    json_reply(res, 200, {{"ok", true}, {"line", name}, {"from_px", {w.from_px.x, w.from_px.y}}, {"to_px", {w.to_px.x, w.to_px.y}}});
}

void HttpSink::post_propose(const httplib::Request& req, httplib::Response& res) {
    ProposalRequest rq;
    if (auto r = read_proposal_request(req.body, rq)) return refuse(res, *r);
    const cv::Mat image = fresh_image();
    if (image.empty()) return json_reply(res, 503, {{"error", "no frame to teach from (no frame processed in 2 s)"}});
    ClassProposal p;
    std::string error;
    try {
        if (!propose_class(image, rq, p, error)) return json_reply(res, 422, {{"error", error}});
    } catch (const cv::Exception& e) {
        return json_reply(res, 422, {{"error", std::string("the proposal failed on this frame: ") + e.what()}});
    }
    ordered_json cls = {{"name", p.cls.name}, {"method", "hsv"}, {"hsv_min", p.cls.hsv_min}, {"hsv_max", p.cls.hsv_max},
                        {"size_m", p.cls.size_m}, {"shape", shape_name(p.cls.shape)}};
    if (p.cls.other_size_m) cls["other_size_m"] = *p.cls.other_size_m;
    ordered_json det = ordered_json::array();
    for (const auto& d : p.detected) det.push_back({{"bbox", rect_json(d.bbox)}, {"iou", d.iou}});
    json_reply(res, 200, {{"class", cls},
                          {"toml", proposal_toml(p, "the web page, box " + rect_json(rq.box).dump())},
                          {"image_size", {image.cols, image.rows}},
                          {"box", rect_json(rq.box)},
                          {"outline_box", rect_json(p.outline_box)},
                          {"surroundings_matched", p.surroundings_matched},
                          {"detected", det},
                          {"found", p.found},
                          {"notes", p.notes}});
}

void HttpSink::post_object(const httplib::Request& req, httplib::Response& res) {
    ClassSetting c;
    if (auto r = read_class_write(req.body, req.matches[1], c)) return refuse(res, *r);
    const auto taught = control_.classes();
    auto in_config = [&](const std::string& n) {
        return std::any_of(config_.objects.begin(), config_.objects.end(), [&](const ObjectClass& o) { return o.name == n; });
    };
    const bool known = in_config(c.name) ||
                       std::any_of(taught.begin(), taught.end(), [&](const ClassSetting& t) { return t.name == c.name; });
    size_t classes = config_.objects.size();
    for (const auto& t : taught)
        if (!in_config(t.name)) ++classes;
    if (!known && classes >= kMaxTaughtClasses)
        return json_reply(res, 409, {{"error", "already " + std::to_string(classes) + " classes; at most " +
                                                   std::to_string(kMaxTaughtClasses) + " (teach over one of them)"}});
    c.origin = "http (" + req.remote_addr + ")";
    control_.set_class(c);
    json_reply(res, 200, {{"ok", true}, {"object", c.name}, {"new_class", !known}});
}

void HttpSink::post_camera(const httplib::Request& req, httplib::Response& res) {
    CameraSetting c;
    if (auto r = read_camera_write(req.body, c)) return refuse(res, *r);
    c.origin = "http (" + req.remote_addr + ")";
    // The capture thread sets them between frames and answers; the camera may refuse.
    const uint64_t ticket = control_.request_camera(c);
    const auto answer = control_.wait_camera_answer(ticket, std::chrono::milliseconds(3000));
    if (!answer) return json_reply(res, 504, {{"error", "the camera did not answer within 3 s (no frames?)"}});
    if (*answer) return json_reply(res, 409, {{"error", **answer}});
    ordered_json reply = {{"ok", true}};
    if (c.exposure_us) reply["exposure_us"] = *c.exposure_us;
    if (c.gain) reply["gain"] = *c.gain;
    json_reply(res, 200, reply);
}

}  // namespace ranged
