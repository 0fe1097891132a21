// Modbus servers. Framing is ours (non-blocking, per client), replies are libmodbus's modbus_reply: a client
// that sends half a frame, garbage or a flood never stalls the other clients or the frame loop.
#include "io/modbus_sink.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <stdexcept>

#include <modbus/modbus-rtu.h>
#include <modbus/modbus-tcp.h>

#include "common/clock.hpp"
#include "common/log.hpp"
#include "common/startup_error.hpp"

namespace ranged {

namespace {

struct Client {
    int fd;
    std::vector<uint8_t> buffer;
    int64_t last_ns;
};

int64_t now_ns() { return monotonic_ns(); }

bool split_endpoint(const std::string& ep, std::string& host, int& port) {
    const auto colon = ep.rfind(':');
    if (colon == std::string::npos) return false;
    host = ep.substr(0, colon);
    port = std::atoi(ep.c_str() + colon + 1);
    return port > 0 && port < 65536;
}

}  // namespace

ModbusSink::ModbusSink(const ModbusConfig& config, ControlState& control, std::vector<std::string> class_names,
                       size_t zone_count, size_t line_count)
    : config_(config), handler_(control, config.write_enable, zone_count, line_count) {
    image_ctx_.class_names = std::move(class_names);
    start_ns_ = now_ns();
    if (!config_.tcp.empty()) {
        std::string host;
        int port = 0;
        if (!split_endpoint(config_.tcp, host, port)) throw StartupError("outputs.modbus.tcp: bad endpoint " + config_.tcp);
        tcp_ctx_ = modbus_new_tcp(host.c_str(), port);
        if (!tcp_ctx_) throw StartupError("Modbus TCP " + config_.tcp + ": " + modbus_strerror(errno));
        // libmodbus sleeps the response timeout before some exception replies; a server must not.
        modbus_set_response_timeout(tcp_ctx_, 0, 1);
        listen_fd_ = modbus_tcp_listen(tcp_ctx_, 16);
        if (listen_fd_ < 0) {
            const std::string why = modbus_strerror(errno);
            modbus_free(tcp_ctx_);
            tcp_ctx_ = nullptr;
            throw StartupError("Modbus TCP " + config_.tcp + ": cannot listen: " + why);
        }
        tcp_thread_ = std::thread([this] { serve_tcp(); });
    }
    if (!config_.rtu.empty()) {
        rtu_ctx_ = modbus_new_rtu(config_.rtu.c_str(), config_.baud, config_.parity, 8, config_.stop_bits);
        if (rtu_ctx_) modbus_set_response_timeout(rtu_ctx_, 0, 1);
        if (!rtu_ctx_ || modbus_set_slave(rtu_ctx_, config_.unit_id) != 0 || modbus_connect(rtu_ctx_) != 0) {
            const std::string why = modbus_strerror(errno);
            if (rtu_ctx_) modbus_free(rtu_ctx_);
            rtu_ctx_ = nullptr;
            finish();
            throw StartupError("Modbus RTU " + config_.rtu + ": cannot open: " + why);
        }
        if (config_.rs485) {
            // Only drivers with TIOCSRS485 support it (USB RS-485 adapters, UARTs with a DE line).
            rs485_ = modbus_rtu_set_serial_mode(rtu_ctx_, MODBUS_RTU_RS485) == 0;
            if (!rs485_)
                log::info("Modbus RTU " + config_.rtu + ": no RS-485 mode on this port (" + modbus_strerror(errno) +
                          "); plain serial");
        }
        rtu_thread_ = std::thread([this] { serve_rtu(); });
    }
}

ModbusSink::~ModbusSink() { finish(); }

std::string ModbusSink::describe() const {
    std::string s;
    if (!config_.tcp.empty()) s += "Modbus TCP " + config_.tcp;
    if (!config_.rtu.empty()) {
        s += std::string(s.empty() ? "" : ", ") + "Modbus RTU " + config_.rtu + " " + std::to_string(config_.baud) + " " +
             config_.parity + std::to_string(config_.stop_bits) + (rs485_ ? " RS-485" : "");
    }
    return s + " (unit " + std::to_string(config_.unit_id) + (config_.write_enable ? ", writes on)" : ", writes off)");
}

void ModbusSink::finish() {
    stop_ = true;
    if (tcp_thread_.joinable()) tcp_thread_.join();
    if (rtu_thread_.joinable()) rtu_thread_.join();
    if (listen_fd_ >= 0) {
        ::close(listen_fd_);
        listen_fd_ = -1;
    }
    if (tcp_ctx_) {
        modbus_free(tcp_ctx_);
        tcp_ctx_ = nullptr;
    }
    if (rtu_ctx_) {
        modbus_close(rtu_ctx_);
        modbus_free(rtu_ctx_);
        rtu_ctx_ = nullptr;
    }
}

void ModbusSink::publish(const Report& r) {
    const int64_t t = now_ns();
    if (r.has_frame) {
        // fps over the last second of wall time (what a PLC would watch).
        if (last_ns_ == 0) last_ns_ = t, last_frames_ = r.frames_processed;
        if (t - last_ns_ >= 1000000000) {
            fps_ = static_cast<double>(r.frames_processed - last_frames_) / (static_cast<double>(t - last_ns_) / 1e9);
            last_ns_ = t;
            last_frames_ = r.frames_processed;
        }
    }
    image_ctx_.fps = fps_;
    image_ctx_.uptime_s = static_cast<uint32_t>((t - start_ns_) / 1000000000);
    image_ctx_.dropped_frames = static_cast<uint32_t>(r.dropped_frames);
    handler_.publish(std::make_shared<const RegisterImage>(build_register_image(r, image_ctx_)));
    ++published_;
}

SinkStats ModbusSink::stats() const {
    SinkStats s;
    s.written = handler_.stats().requests;
    s.dropped = handler_.stats().dropped;
    return s;
}

void ModbusSink::serve_tcp() {
    std::vector<Client> clients;
    std::vector<uint8_t> chunk(1024);
    const int64_t idle_ns = static_cast<int64_t>(config_.idle_timeout_ms) * 1000000;
    auto drop = [&](size_t i) {
        ::close(clients[i].fd);
        clients.erase(clients.begin() + static_cast<long>(i));
    };
    while (!stop_) {
        std::vector<pollfd> fds;
        fds.push_back({listen_fd_, POLLIN, 0});
        for (const auto& c : clients) fds.push_back({c.fd, POLLIN, 0});
        const int n = ::poll(fds.data(), fds.size(), 100);
        if (n < 0 && errno != EINTR) {
            log::rate_limited(log::Level::Error, "mb-poll", std::string("Modbus TCP poll: ") + std::strerror(errno));
            std::this_thread::sleep_for(std::chrono::milliseconds(100));
            continue;
        }
        const int64_t t = now_ns();
        // Walk clients from the back so that dropping one keeps the others' indices valid.
        for (size_t i = clients.size(); i-- > 0;) {
            const short ev = fds[i + 1].revents;
            if (ev & (POLLERR | POLLHUP | POLLNVAL)) {
                drop(i);
                continue;
            }
            if (!(ev & POLLIN)) {
                if (t - clients[i].last_ns > idle_ns) {
                    log::rate_limited(log::Level::Info, "mb-idle", "Modbus TCP: idle client disconnected");
                    drop(i);
                }
                continue;
            }
            const ssize_t got = ::recv(clients[i].fd, chunk.data(), chunk.size(), MSG_DONTWAIT);
            if (got <= 0) {
                if (got < 0 && (errno == EAGAIN || errno == EINTR)) continue;
                drop(i);
                continue;
            }
            Client& c = clients[i];
            c.last_ns = t;
            c.buffer.insert(c.buffer.end(), chunk.begin(), chunk.begin() + got);
            bool bad = false;
            int served = 0;
            // At most 32 requests per client per round: a flooding client cannot starve the others.
            while (c.buffer.size() >= 7 && served < 32) {
                const uint16_t proto = static_cast<uint16_t>((c.buffer[2] << 8) | c.buffer[3]);
                const uint16_t len = static_cast<uint16_t>((c.buffer[4] << 8) | c.buffer[5]);
                if (proto != 0 || len < 2 || len > MODBUS_TCP_MAX_ADU_LENGTH - 6) {
                    bad = true;  // not Modbus TCP: a byte stream cannot be resynchronised, so drop the client
                    break;
                }
                const size_t total = 6u + len;
                if (c.buffer.size() < total) break;
                modbus_set_socket(tcp_ctx_, c.fd);
                handler_.handle(tcp_ctx_, ModbusTransport::Tcp, c.buffer.data(), total);
                c.buffer.erase(c.buffer.begin(), c.buffer.begin() + static_cast<long>(total));
                ++served;
            }
            if (bad) {
                log::rate_limited(log::Level::Warn, "mb-garbage", "Modbus TCP: client sent a non-Modbus frame; disconnected");
                drop(i);
            }
        }
        if (fds[0].revents & POLLIN) {
            const int fd = ::accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC);
            if (fd >= 0) {
                if (static_cast<int>(clients.size()) >= config_.max_clients) {
                    log::rate_limited(log::Level::Warn, "mb-max",
                                      "Modbus TCP: client refused, max_clients = " + std::to_string(config_.max_clients));
                    ::close(fd);
                } else {
                    // A client that stops reading must not block this thread: replies time out after 200 ms.
                    timeval tv{0, 200000};
                    ::setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
                    int one = 1;
                    ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
                    clients.push_back({fd, {}, t});
                }
            }
        }
    }
    for (auto& c : clients) ::close(c.fd);
}

void ModbusSink::serve_rtu() {
    const int fd = modbus_get_socket(rtu_ctx_);
    // A frame ends after 3.5 character times of silence (fixed 1.75 ms above 19200 baud, as the standard says).
    const double char_s = 11.0 / config_.baud;
    const int t35_ms = std::max(2, static_cast<int>(std::ceil(config_.baud > 19200 ? 1.75 : 3.5 * char_s * 1000.0)));
    std::vector<uint8_t> frame;
    uint8_t chunk[512];
    while (!stop_) {
        pollfd p{fd, POLLIN, 0};
        const int n = ::poll(&p, 1, frame.empty() ? 100 : t35_ms);
        if (n < 0) {
            if (errno == EINTR) continue;
            log::rate_limited(log::Level::Error, "rtu-poll", std::string("Modbus RTU: ") + std::strerror(errno));
            std::this_thread::sleep_for(std::chrono::milliseconds(100));
            continue;
        }
        if (n > 0 && (p.revents & POLLIN)) {
            const ssize_t got = ::read(fd, chunk, sizeof chunk);
            if (got > 0) {
                frame.insert(frame.end(), chunk, chunk + got);
                if (frame.size() > MODBUS_RTU_MAX_ADU_LENGTH * 2) frame.clear();  // line noise, not a frame
            }
            continue;
        }
        if (n > 0 && (p.revents & (POLLHUP | POLLERR))) {
            // A pty whose other end closed reports HUP until it is reopened; do not spin on it.
            std::this_thread::sleep_for(std::chrono::milliseconds(50));
        }
        if (frame.empty()) continue;
        const bool crc_ok = frame.size() >= 4 &&
                            modbus_crc16(frame.data(), frame.size() - 2) ==
                                static_cast<uint16_t>(frame[frame.size() - 2] | (frame[frame.size() - 1] << 8));
        const uint8_t unit = frame[0];
        if (crc_ok && (unit == config_.unit_id || unit == 0)) {
            handler_.handle(rtu_ctx_, ModbusTransport::Rtu, frame.data(), frame.size());
        } else if (!crc_ok) {
            log::rate_limited(log::Level::Warn, "rtu-crc", "Modbus RTU: frame with a bad CRC dropped");
        }
        frame.clear();
    }
}

}  // namespace ranged
