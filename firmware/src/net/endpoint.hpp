// A TCP listening address as the config writes it (HOST:PORT, [IPv6]:PORT), parsed and resolved the same way
// by the config check and by the server that binds it, so that what was checked is what is bound.
#pragma once

#include <netinet/in.h>
#include <sys/socket.h>

#include <optional>
#include <string>
#include <vector>

namespace ranged {

struct Endpoint {
    std::string host;  // without brackets: "0.0.0.0", "::1", "localhost"
    int port = 0;
};

// One address to bind.
struct BindAddress {
    sockaddr_storage addr{};
    socklen_t len = 0;
    int family = 0;
    std::string text;  // "127.0.0.1:1502", "[::1]:1502"
};

// Syntax only: HOST:PORT with a port of 1 to 65535; an IPv6 address must be bracketed, a host of digits and
// dots must be a valid IPv4 address. On failure, error says what was expected.
std::optional<Endpoint> parse_endpoint(const std::string& text, std::string& error);

// Every address the host resolves to for a passive (listening) socket: a literal without a lookup, a name
// through getaddrinfo (/etc/hosts, then DNS). Empty with error set when it does not resolve.
std::vector<BindAddress> resolve_endpoint(const Endpoint& ep, std::string& error);

// An MQTT broker URL: mqtt://HOST[:PORT] (1883) or mqtts://HOST[:PORT] (8883, TLS), HOST as parse_endpoint
// takes it. Syntax only: the broker is resolved when the client connects, and retried while it does not.
struct BrokerUrl {
    bool tls = false;
    Endpoint endpoint;
};
std::optional<BrokerUrl> parse_broker_url(const std::string& text, std::string& error);

}  // namespace ranged
