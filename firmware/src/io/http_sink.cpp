// The web page and its JSON API (docs/http.md).
#include "io/http_sink.hpp"

#include <httplib.h>

#include <algorithm>
#include <chrono>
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

namespace ranged {

const char* http_page_html();  // generated from firmware/web/index.html

namespace {

using nlohmann::ordered_json;
constexpr int64_t kViewerIdleNs = 2'000'000'000;  // a viewer that has not asked for 2 s is gone
constexpr size_t kMaxBodyBytes = 16 * 1024;       // a zone write is a few dozen bytes
constexpr size_t kHistorySamples = 1200;          // 10 minutes at 2 a second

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
    if (report.time_s - last_sample_t_ >= 0.5 || report.time_s < last_sample_t_) {
        uint32_t in = 0, out = 0;
        for (const auto& l : report.lines) in += l.in, out += l.out;
        history_.push_back({report.time_s, report.nearest_m, in, out});
        if (history_.size() > kHistorySamples) history_.pop_front();
        last_sample_t_ = report.time_s;
    }
    const bool watched = now - last_view_request_ns_ < kViewerIdleNs;
    const int64_t period_ns = static_cast<int64_t>(1e9 / http_.view_fps);
    if (watched && !report.image.empty() && now - last_capture_ns_ >= period_ns) {
        // One copy per view frame (0.3 MB at 640x480), so the capture's buffers are never held by the web.
        to_encode_image_ = report.image.clone();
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
        cv::Mat image;
        {
            std::unique_lock<std::mutex> lock(mutex_);
            frame_cv_.wait(lock, [&] { return stopping_ || to_encode_; });
            if (stopping_) return;
            r.swap(to_encode_);
            image = std::move(to_encode_image_);
            to_encode_image_ = cv::Mat();
        }
        auto jpeg = std::make_shared<const std::vector<uint8_t>>(draw_and_encode(image, *r));
        ++frames_encoded_;
        {
            std::lock_guard<std::mutex> lock(mutex_);
            jpeg_ = jpeg;
            ++jpeg_seq_;
        }
        jpeg_cv_.notify_all();
    }
}

std::vector<uint8_t> HttpSink::draw_and_encode(const cv::Mat& image, const Report& r) const {
    cv::Mat view;
    const double scale = static_cast<double>(http_.view_width_px) / image.cols;
    cv::resize(image, view, cv::Size(), scale, scale, scale < 1 ? cv::INTER_AREA : cv::INTER_LINEAR);
    auto P = [&](double x, double y) { return cv::Point(static_cast<int>(x * scale), static_cast<int>(y * scale)); };
    const double font = std::max(0.4, 0.5 * view.cols / 640.0);
    const cv::Scalar green(60, 200, 60), red(40, 40, 230), orange(0, 160, 255), white(255, 255, 255);
    const bool faulted = r.faults != 0;
    // Zones: their polygon (the whole image when none), coloured by state.
    for (size_t i = 0; i < r.zones.size() && i < config_.zones.size(); ++i) {
        const auto& z = r.zones[i];
        const auto& zc = config_.zones[i];
        std::vector<cv::Point> poly;
        for (const auto& p : zc.region_px) poly.push_back(P(p.x, p.y));
        if (poly.empty()) poly = {P(2, 2), P(image.cols - 3, 2), P(image.cols - 3, image.rows - 3), P(2, image.rows - 3)};
        const cv::Scalar c = faulted ? orange : z.alarm ? red : green;
        cv::polylines(view, poly, true, c, 2);
        const std::string label = z.name + ": " + (faulted ? "fault" : z.alarm ? "ALARM" : "clear") + " < " +
                                  fixed(control_.zones().at(i).distance_m, 2) + " m";
        cv::putText(view, label, poly[0] + cv::Point(4, static_cast<int>(18 + 18 * i)), cv::FONT_HERSHEY_SIMPLEX, font, c, 2);
    }
    // Objects: box, class, id and distance.
    for (const auto& o : r.objects) {
        const cv::Rect b(P(o.bbox.x, o.bbox.y), P(o.bbox.x + o.bbox.width, o.bbox.y + o.bbox.height));
        cv::rectangle(view, b, cv::Scalar(255, 200, 0), 2);
        const std::string label = o.class_name + " #" + std::to_string(o.id) +
                                  (o.distance_m ? " " + fixed(*o.distance_m, 2) + " m" : std::string());
        cv::putText(view, label, b.tl() + cv::Point(0, -4), cv::FONT_HERSHEY_SIMPLEX, font, cv::Scalar(255, 200, 0), 2);
    }
    // Counting lines with their counts and the last crossing.
    for (size_t i = 0; i < r.lines.size() && i < config_.lines.size(); ++i) {
        const auto& lc = config_.lines[i];
        const cv::Point a = P(lc.from_px.x, lc.from_px.y), b = P(lc.to_px.x, lc.to_px.y);
        cv::line(view, a, b, cv::Scalar(255, 0, 255), 2);
        std::string label = lc.name + " in " + std::to_string(r.lines[i].in) + " out " + std::to_string(r.lines[i].out);
        if (r.last_event && r.last_event->line == static_cast<int>(i))
            label += " (last: " + std::string(r.last_event->in ? "in" : "out") + " at frame " +
                     std::to_string(r.last_event->frame) + ")";
        cv::putText(view, label, (a + b) / 2 + cv::Point(4, -6), cv::FONT_HERSHEY_SIMPLEX, font, cv::Scalar(255, 0, 255), 2);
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
    cv::putText(view, "frame " + std::to_string(r.frame), cv::Point(6, view.rows - 8), cv::FONT_HERSHEY_SIMPLEX, font,
                white, 1);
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
                    {"view_frames_encoded", frames_encoded_.load()},
                    {"requests", requests_.load()},
                    {"refused", refused_.load()}});
    });
    s.Get("/api/config", [this](const httplib::Request&, httplib::Response& res) {
        json_reply(res, 200, with_zone_settings(config_json_, control_.zones(), true));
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
    s.Get("/api/frame.jpg", [this](const httplib::Request&, httplib::Response& res) {
        std::shared_ptr<const std::vector<uint8_t>> jpeg;
        {
            std::unique_lock<std::mutex> lock(mutex_);
            last_view_request_ns_ = monotonic_ns();
            const uint64_t seq = jpeg_seq_;
            // A newer view than the last one asked for, or the first: the frame loop makes it within a period.
            jpeg_cv_.wait_for(lock, std::chrono::seconds(2), [&] { return stopping_ || jpeg_seq_ > seq; });
            jpeg = jpeg_;
        }
        if (!jpeg) return json_reply(res, 503, {{"error", "no frame to show yet (no frame processed in 2 s)"}});
        res.set_header("Cache-Control", "no-store");
        res.set_content(std::string(jpeg->begin(), jpeg->end()), "image/jpeg");
    });
    s.Post(R"(/api/zones/([A-Za-z0-9_-]+))", [this](const httplib::Request& req, httplib::Response& res) { post_zone(req, res); });
    s.set_error_handler([](const httplib::Request&, httplib::Response& res) {
        if (res.body.empty()) {
            const std::string what = res.status == 404   ? "no such page or API"
                                     : res.status == 413 ? "request body too large"
                                                         : "request refused";
            json_reply(res, res.status, {{"error", what}});
        }
    });
}

void HttpSink::post_zone(const httplib::Request& req, httplib::Response& res) {
    const std::string name = req.matches[1];
    const auto it = std::find_if(config_.zones.begin(), config_.zones.end(), [&](const ZoneConfig& z) { return z.name == name; });
    if (it == config_.zones.end()) return json_reply(res, 404, {{"error", "no zone is named \"" + name + "\""}});
    const size_t k = static_cast<size_t>(it - config_.zones.begin());
    const ordered_json body = ordered_json::parse(req.body, nullptr, false);
    if (body.is_discarded() || !body.is_object())
        return json_reply(res, 400, {{"error", "the body must be a JSON object, e.g. {\"distance_m\": 0.8}"}});
    std::optional<double> d, h;
    for (const char* key : {"distance_m", "hysteresis_m"}) {
        if (!body.contains(key)) continue;
        if (!body[key].is_number()) return json_reply(res, 400, {{"error", std::string(key) + ": expected a number in metres"}});
        (std::string(key) == "distance_m" ? d : h) = body[key].get<double>();
    }
    if (!d && !h) return json_reply(res, 400, {{"error", "expected distance_m and/or hysteresis_m"}});
    ZoneSetting next = control_.zones().at(k);
    if (d) next.distance_m = *d;
    if (h) next.hysteresis_m = *h;
    if (const auto why = zone_setting_problem(next)) return json_reply(res, 400, {{"error", *why}});
    // The one checked path: applied at the next frame boundary, logged with who, kept as an override.
    control_.set_zone(k, d, h, "http (" + req.remote_addr + ")");
    json_reply(res, 200, {{"ok", true}, {"zone", name}, {"distance_m", next.distance_m}, {"hysteresis_m", next.hysteresis_m}});
}

}  // namespace ranged
