// Modbus servers. Framing is ours (non-blocking, per client), replies are libmodbus's modbus_reply: a client
// that sends half a frame, garbage, a flood, never reads its replies or holds a connection open without
// asking anything never stalls the other clients or the frame loop, and never keeps a PLC out.
#include "io/modbus_sink.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <linux/sockios.h>
#include <sys/ioctl.h>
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
#include "net/endpoint.hpp"

namespace ranged {

namespace {

struct Client {
    int fd;
    std::vector<uint8_t> buffer;
    int64_t connected_ns;
    int64_t last_request_ns = 0;  // the last complete request; 0: none yet
    int64_t partial_since_ns = 0;  // the first byte of a request not yet complete; 0: none
    int64_t stalled_since_ns = 0;  // replies over kOutputLimitBytes, not read by the client; 0: not stalled
};

// A Modbus TCP request is at most 260 bytes and comes in one segment: one that is not complete within a
// second is a client trickling bytes to hold its connection (each byte would reset an idle timer).
constexpr int64_t kRequestDeadlineNs = 1000000000;
// Replies the client has not read yet, in the kernel's send queue. Above this its requests wait (so a client
// that pipelines and never reads costs nothing); still above it after kRequestDeadlineNs, it is dropped.
constexpr int kOutputLimitBytes = 4096;
// Connections accepted per round of the server loop: a storm of connects cannot starve the clients' requests.
constexpr int kAcceptsPerRound = 64;

int64_t now_ns() { return monotonic_ns(); }

int unsent_bytes(int fd) {
    int n = 0;
    return ::ioctl(fd, SIOCOUTQ, &n) == 0 ? n : 0;
}

}  // namespace

ModbusSink::ModbusSink(const ModbusConfig& config, ControlState& control, std::vector<std::string> class_names,
                       size_t zone_count, size_t line_count)
    : config_(config), handler_(control, config.write_enable, zone_count, line_count) {
    image_ctx_.class_names = std::move(class_names);
    start_ns_ = now_ns();
    if (!config_.tcp.empty()) {
        // The config check resolved the same address; it is resolved again here, as the host may have changed.
        std::string error;
        const auto ep = parse_endpoint(config_.tcp, error);
        const auto addresses = ep ? resolve_endpoint(*ep, error) : std::vector<BindAddress>{};
        if (addresses.empty()) throw StartupError("outputs.modbus.tcp: " + error);
        // The context only formats replies (modbus_reply) on the socket set per request; binding and
        // accepting are ours, so that every address a name resolves to is bound, IPv6 too.
        tcp_ctx_ = modbus_new_tcp_pi(ep->host.c_str(), std::to_string(ep->port).c_str());
        if (!tcp_ctx_) throw StartupError("Modbus TCP " + config_.tcp + ": " + modbus_strerror(errno));
        // libmodbus sleeps the response timeout before some exception replies; a server must not.
        modbus_set_response_timeout(tcp_ctx_, 0, 1);
        const bool both_families = std::any_of(addresses.begin(), addresses.end(), [](const BindAddress& a) {
            return a.family == AF_INET;
        }) && std::any_of(addresses.begin(), addresses.end(), [](const BindAddress& a) { return a.family == AF_INET6; });
        for (const auto& a : addresses) {
            const int fd = ::socket(a.family, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
            int one = 1;
            if (fd >= 0) ::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
            // "[::]" alone takes IPv4 too (the kernel default); with an IPv4 address beside it, each its own.
            if (fd >= 0 && a.family == AF_INET6 && both_families)
                ::setsockopt(fd, IPPROTO_IPV6, IPV6_V6ONLY, &one, sizeof one);
            if (fd < 0 || ::bind(fd, reinterpret_cast<const sockaddr*>(&a.addr), a.len) != 0 ||
                ::listen(fd, SOMAXCONN) != 0) {
                const std::string why = std::strerror(errno);
                if (fd >= 0) ::close(fd);
                finish();
                throw StartupError("Modbus TCP " + config_.tcp + ": cannot listen on " + a.text + ": " + why);
            }
            listen_fds_.push_back(fd);
            bound_.push_back(a.text);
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
    if (!config_.tcp.empty()) {
        s += "Modbus TCP " + config_.tcp;
        // What was bound, when the config named a host: "localhost:1502" is 127.0.0.1 and ::1.
        if (bound_.size() != 1 || bound_[0] != config_.tcp) {
            std::string list;
            for (const auto& b : bound_) list += (list.empty() ? "" : ", ") + b;
            s += " (" + list + ")";
        }
    }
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
    for (const int fd : listen_fds_) ::close(fd);
    listen_fds_.clear();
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
    s.dropped = handler_.stats().dropped + dropped_clients_;
    return s;
}

void ModbusSink::serve_tcp() {
    std::vector<Client> clients;
    std::vector<uint8_t> chunk(1024);
    const int64_t idle_ns = static_cast<int64_t>(config_.idle_timeout_ms) * 1000000;
    const size_t n_listen = listen_fds_.size();
    auto drop = [&](size_t i) {
        ::close(clients[i].fd);
        clients.erase(clients.begin() + static_cast<long>(i));
    };
    while (!stop_) {
        std::vector<pollfd> fds;
        for (const int fd : listen_fds_) fds.push_back({fd, POLLIN, 0});
        const int64_t before = now_ns();
        for (auto& c : clients) {
            // A client whose replies pile up unread is not read from until it catches up.
            const bool over = unsent_bytes(c.fd) > kOutputLimitBytes;
            if (over && !c.stalled_since_ns) c.stalled_since_ns = before;
            if (!over) c.stalled_since_ns = 0;
            fds.push_back({c.fd, static_cast<short>(over ? 0 : POLLIN), 0});
        }
        const int n = ::poll(fds.data(), fds.size(), 100);
        if (n < 0 && errno != EINTR) {
            log::rate_limited(log::Level::Error, "mb-poll", std::string("Modbus TCP poll: ") + std::strerror(errno));
            std::this_thread::sleep_for(std::chrono::milliseconds(100));
            continue;
        }
        const int64_t t = now_ns();
        // Walk clients from the back so that dropping one keeps the others' indices valid.
        for (size_t i = clients.size(); i-- > 0;) {
            Client& c = clients[i];
            const short ev = fds[i + n_listen].revents;
            if (ev & (POLLERR | POLLHUP | POLLNVAL)) {
                drop(i);
                continue;
            }
            if (c.stalled_since_ns && t - c.stalled_since_ns > kRequestDeadlineNs) {
                log::rate_limited(log::Level::Warn, "mb-stalled", "Modbus TCP: client does not read its replies; disconnected");
                ++dropped_clients_;
                drop(i);
                continue;
            }
            if (c.partial_since_ns && t - c.partial_since_ns > kRequestDeadlineNs) {
                log::rate_limited(log::Level::Warn, "mb-partial",
                                  "Modbus TCP: request not complete within 1 s of its first byte; disconnected");
                ++dropped_clients_;
                drop(i);
                continue;
            }
            if (!(ev & POLLIN)) {
                if (t - std::max(c.connected_ns, c.last_request_ns) > idle_ns) {
                    log::rate_limited(log::Level::Info, "mb-idle", "Modbus TCP: idle client disconnected");
                    drop(i);
                }
                continue;
            }
            const ssize_t got = ::recv(c.fd, chunk.data(), chunk.size(), MSG_DONTWAIT);
            if (got <= 0) {
                if (got < 0 && (errno == EAGAIN || errno == EINTR)) continue;
                drop(i);
                continue;
            }
            c.buffer.insert(c.buffer.end(), chunk.begin(), chunk.begin() + got);
            bool bad = false;
            int served = 0;
            // At most 32 requests per client per round, and none while its replies wait unread: a flooding
            // client cannot starve the others.
            while (c.buffer.size() >= 7 && served < 32 && unsent_bytes(c.fd) <= kOutputLimitBytes) {
                const uint16_t proto = static_cast<uint16_t>((c.buffer[2] << 8) | c.buffer[3]);
                const uint16_t len = static_cast<uint16_t>((c.buffer[4] << 8) | c.buffer[5]);
                if (proto != 0 || len < 2 || len > MODBUS_TCP_MAX_ADU_LENGTH - 6) {
                    bad = true;  // not Modbus TCP: a byte stream cannot be resynchronised, so drop the client
                    break;
                }
                const size_t total = 6u + len;
                if (c.buffer.size() < total) break;
                modbus_set_socket(tcp_ctx_, c.fd);
                errno = 0;
                // The socket is non-blocking: a reply that does not fit is not waited for (the client is
                // dropped below, as its stream would be cut mid-reply).
                if (!handler_.handle(tcp_ctx_, ModbusTransport::Tcp, c.buffer.data(), total) &&
                    (errno == EAGAIN || errno == EWOULDBLOCK)) {
                    bad = true;
                    break;
                }
                c.buffer.erase(c.buffer.begin(), c.buffer.begin() + static_cast<long>(total));
                c.last_request_ns = t;
                ++served;
            }
            c.partial_since_ns = c.buffer.empty() ? 0 : (c.partial_since_ns ? c.partial_since_ns : t);
            if (bad) {
                log::rate_limited(log::Level::Warn, "mb-garbage",
                                  "Modbus TCP: client sent a non-Modbus frame or cannot take its reply; disconnected");
                ++dropped_clients_;
                drop(i);
            }
        }
        for (size_t l = 0; l < n_listen; ++l) {
            if (!(fds[l].revents & POLLIN)) continue;
            for (int k = 0; k < kAcceptsPerRound; ++k) {
                const int fd = ::accept4(listen_fds_[l], nullptr, nullptr, SOCK_CLOEXEC | SOCK_NONBLOCK);
                if (fd < 0) break;  // EAGAIN: none left
                if (static_cast<int>(clients.size()) >= config_.max_clients) {
                    // Full: the newcomer takes the place of a client that has gone quiet. A PLC that polls keeps
                    // its place; connections opened to lock it out do not. First one whose peer has closed, then
                    // one that has asked nothing for over a second, then one that has asked nothing yet, then the
                    // one whose last request is the oldest; the oldest first within each.
                    size_t victim = 0;
                    std::pair<int, int64_t> best{99, 0};
                    for (size_t j = 0; j < clients.size(); ++j) {
                        const Client& c = clients[j];
                        uint8_t b = 0;
                        const bool closed = ::recv(c.fd, &b, 1, MSG_PEEK | MSG_DONTWAIT) == 0;
                        const int rank = closed                                                  ? 0
                                         : !c.last_request_ns && t - c.connected_ns > kRequestDeadlineNs ? 1
                                         : !c.last_request_ns                                   ? 2
                                                                                                : 3;
                        const std::pair<int, int64_t> key{rank, std::max(c.connected_ns, c.last_request_ns)};
                        if (key < best) best = key, victim = j;
                    }
                    log::rate_limited(log::Level::Warn, "mb-max",
                                      "Modbus TCP: max_clients = " + std::to_string(config_.max_clients) +
                                          " reached; the longest-waiting client is closed for a new one");
                    ++dropped_clients_;
                    drop(victim);
                }
                int one = 1;
                ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
                clients.push_back({fd, {}, t});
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
