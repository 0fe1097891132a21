// The sensor's web page (docs/http.md), served with cpp-httplib (Debian's libcpp-httplib): a live view with
// what the daemon detects drawn on it, the record, status, register map and effective config as JSON, a
// history for plots, and, with write_enable and the token, zone thresholds set from the page.
//
// The frame loop never waits for the web: publish() keeps a pointer to the report and, only while someone
// watches and at most view_fps times a second, a copy of the frame; drawing and JPEG encoding run on the
// sink's own encoder thread, requests on the server's worker threads. A slow viewer gets fewer frames.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core/mat.hpp>

#include "common/control.hpp"
#include "config/config.hpp"
#include "io/sink.hpp"
#include "vision/depth_view.hpp"

namespace httplib {
class Server;
struct Request;
struct Response;
}  // namespace httplib

namespace ranged {

class HttpSink : public Sink {
public:
    // Binds at start-up; throws StartupError naming the key when it cannot (address in use, token unreadable).
    // `config_json`: the config file as JSON, served with the zones in effect as /api/config.
    HttpSink(const HttpConfig& http, const Config& config, ControlState& control, nlohmann::ordered_json config_json);
    ~HttpSink() override;
    std::string name() const override { return "http"; }
    void publish(const Report& report) override;
    void publish_idle(const Report& report) override;
    void finish() override;
    SinkStats stats() const override;
    std::string describe() const;

private:
    struct Sample {
        double t_s;
        std::optional<double> nearest_m;
        uint32_t in, out;
    };

    void routes();
    bool authorized(const httplib::Request& req, httplib::Response& res) const;
    void encoder();
    std::vector<uint8_t> draw_and_encode(const cv::Mat& image, const Report& r, bool depth) const;
    void post_zone(const httplib::Request& req, httplib::Response& res);
    void post_line(const httplib::Request& req, httplib::Response& res);
    void post_propose(const httplib::Request& req, httplib::Response& res);
    void post_object(const httplib::Request& req, httplib::Response& res);
    void post_camera(const httplib::Request& req, httplib::Response& res);
    // The image size of the frames now (0 x 0 before the first): what drawn regions and lines are checked against.
    cv::Size image_size() const;
    // A full-resolution frame no older than a view period, for a class proposal; empty when none comes in 2 s.
    cv::Mat fresh_image();

    HttpConfig http_;
    Config config_;
    ControlState& control_;
    std::string token_;
    nlohmann::ordered_json config_json_;
    std::unique_ptr<httplib::Server> server_;
    std::string bound_;
    std::thread server_thread_, encoder_thread_;

    mutable std::mutex mutex_;
    std::condition_variable frame_cv_, jpeg_cv_;
    std::shared_ptr<const Report> latest_;
    std::shared_ptr<const Report> to_encode_;  // with its own copy of the frame
    cv::Mat to_encode_image_, to_encode_right_;
    std::unique_ptr<DepthView> depth_;  // the depth toggle's renderer: a stereo config with its calibration
    std::string no_depth_why_;          // why there is none
    int64_t last_depth_request_ns_ = 0;  // a depth viewer within the last 2 s: the encoder renders it too
    std::shared_ptr<const std::vector<uint8_t>> depth_jpeg_;
    uint64_t depth_seq_ = 0;
    cv::Mat last_image_;   // the frame of the last view encoded, full resolution (a proposal's image)
    cv::Size image_size_;  // of the latest frame
    std::shared_ptr<const std::vector<uint8_t>> jpeg_;
    uint64_t jpeg_seq_ = 0;
    int64_t jpeg_frame_ = -1, jpeg_arrival_ns_ = 0;  // the view's frame and when the camera delivered it
    int64_t last_view_request_ns_ = 0;  // a viewer within the last 2 s keeps the encoder busy
    int64_t last_capture_ns_ = 0;
    std::deque<Sample> history_;  // 2 samples a second, the last 10 minutes
    double last_sample_t_ = -1e9;
    bool stopping_ = false;
    SinkStats stats_;
    mutable std::atomic<uint64_t> requests_{0}, refused_{0}, frames_encoded_{0};
    int64_t start_ns_ = 0;
};

}  // namespace ranged
