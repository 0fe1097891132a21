#include "net/endpoint.hpp"

#include <arpa/inet.h>
#include <netdb.h>

#include <algorithm>
#include <cctype>
#include <cstring>

namespace ranged {

std::optional<Endpoint> parse_endpoint(const std::string& text, std::string& error) {
    const std::string expected = "expected HOST:PORT (IPv6 in brackets, [::1]:502) with a port of 1 to 65535, found \"" +
                                 text + "\"";
    const auto colon = text.rfind(':');
    if (colon == std::string::npos || colon == 0 || colon + 1 >= text.size()) {
        error = expected;
        return std::nullopt;
    }
    const std::string port_text = text.substr(colon + 1);
    if (port_text.size() > 5 ||
        !std::all_of(port_text.begin(), port_text.end(), [](char c) { return std::isdigit(static_cast<unsigned char>(c)); })) {
        error = expected;
        return std::nullopt;
    }
    Endpoint ep;
    ep.port = std::stoi(port_text);
    if (ep.port < 1 || ep.port > 65535) {
        error = expected;
        return std::nullopt;
    }
    std::string host = text.substr(0, colon);
    if (host.front() == '[') {
        in6_addr a6{};
        if (host.size() < 3 || host.back() != ']' || inet_pton(AF_INET6, host.substr(1, host.size() - 2).c_str(), &a6) != 1) {
            error = "\"" + host + "\" is not an IPv6 address in brackets";
            return std::nullopt;
        }
        ep.host = host.substr(1, host.size() - 2);
        return ep;
    }
    if (host.find(':') != std::string::npos) {
        error = "an IPv6 address must be in brackets: [" + host + "]:" + port_text;
        return std::nullopt;
    }
    if (std::all_of(host.begin(), host.end(), [](char c) { return std::isdigit(static_cast<unsigned char>(c)) || c == '.'; })) {
        in_addr a4{};
        if (inet_pton(AF_INET, host.c_str(), &a4) != 1) {
            error = "\"" + host + "\" is not an IPv4 address (four numbers of 0 to 255)";
            return std::nullopt;
        }
    } else {
        const bool name_ok = host.size() <= 253 && std::all_of(host.begin(), host.end(), [](char c) {
            return std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '.';
        });
        if (!name_ok) {
            error = "\"" + host + "\" is not a host name or an IP address";
            return std::nullopt;
        }
    }
    ep.host = host;
    return ep;
}

std::vector<BindAddress> resolve_endpoint(const Endpoint& ep, std::string& error) {
    addrinfo hints{};
    hints.ai_family = AF_UNSPEC;
    hints.ai_socktype = SOCK_STREAM;
    // No AI_ADDRCONFIG: it hides ::1 on a machine whose only IPv6 address is the loopback.
    hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
    addrinfo* list = nullptr;
    const std::string port = std::to_string(ep.port);
    const int rc = getaddrinfo(ep.host.c_str(), port.c_str(), &hints, &list);
    std::vector<BindAddress> out;
    if (rc != 0) {
        error = "\"" + ep.host + "\" does not resolve: " + gai_strerror(rc);
        return out;
    }
    for (const addrinfo* a = list; a; a = a->ai_next) {
        if (a->ai_family != AF_INET && a->ai_family != AF_INET6) continue;
        BindAddress b;
        std::memcpy(&b.addr, a->ai_addr, a->ai_addrlen);
        b.len = a->ai_addrlen;
        b.family = a->ai_family;
        char buf[INET6_ADDRSTRLEN] = {0};
        const void* raw = a->ai_family == AF_INET ? static_cast<const void*>(&reinterpret_cast<const sockaddr_in*>(a->ai_addr)->sin_addr)
                                                  : static_cast<const void*>(&reinterpret_cast<const sockaddr_in6*>(a->ai_addr)->sin6_addr);
        inet_ntop(a->ai_family, raw, buf, sizeof buf);
        b.text = a->ai_family == AF_INET ? std::string(buf) + ":" + port : "[" + std::string(buf) + "]:" + port;
        const bool seen = std::any_of(out.begin(), out.end(), [&](const BindAddress& o) { return o.text == b.text; });
        if (!seen) out.push_back(b);
    }
    freeaddrinfo(list);
    if (out.empty()) error = "\"" + ep.host + "\" has no IPv4 or IPv6 address";
    return out;
}

std::optional<BrokerUrl> parse_broker_url(const std::string& text, std::string& error) {
    BrokerUrl url;
    std::string rest;
    if (text.rfind("mqtt://", 0) == 0) {
        rest = text.substr(7);
    } else if (text.rfind("mqtts://", 0) == 0) {
        url.tls = true;
        rest = text.substr(8);
    } else {
        error = "\"" + text + "\": expected mqtt://HOST[:PORT] or mqtts://HOST[:PORT]";
        return std::nullopt;
    }
    if (!rest.empty() && rest.back() == '/') rest.pop_back();
    if (rest.empty() || rest.find_first_of("/?#@") != std::string::npos) {
        error = "\"" + text + "\": expected mqtt://HOST[:PORT] or mqtts://HOST[:PORT] (no path, user or query)";
        return std::nullopt;
    }
    // A port is given when the text after the last ':' closes the host: not inside an IPv6 literal's brackets.
    const auto colon = rest.rfind(':');
    const bool has_port = colon != std::string::npos && rest.find(']', colon) == std::string::npos &&
                          (rest.front() == '[' || rest.find(':') == colon);
    const std::string hostport = has_port ? rest : rest + ":" + (url.tls ? "8883" : "1883");
    const auto ep = parse_endpoint(hostport, error);
    if (!ep) return std::nullopt;
    url.endpoint = *ep;
    return url;
}

}  // namespace ranged
