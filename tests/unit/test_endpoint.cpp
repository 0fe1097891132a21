// The Modbus TCP address as the config writes it: the check and the server parse it with the same code.
#include <gtest/gtest.h>

#include "net/endpoint.hpp"

namespace ranged {
namespace {

std::string refusal(const std::string& text) {
    std::string error;
    const auto ep = parse_endpoint(text, error);
    EXPECT_FALSE(ep) << text;
    return error;
}

TEST(Endpoint, ParsesIpv4Ipv6AndNames) {
    std::string error;
    auto ep = parse_endpoint("0.0.0.0:502", error);
    ASSERT_TRUE(ep);
    EXPECT_EQ(ep->host, "0.0.0.0");
    EXPECT_EQ(ep->port, 502);
    ep = parse_endpoint("[::1]:1502", error);
    ASSERT_TRUE(ep);
    EXPECT_EQ(ep->host, "::1");
    EXPECT_EQ(ep->port, 1502);
    ep = parse_endpoint("plc-gateway.local:65535", error);
    ASSERT_TRUE(ep);
    EXPECT_EQ(ep->host, "plc-gateway.local");
}

TEST(Endpoint, RefusesWhatCannotBeBound) {
    // inet_addr("999.1.1.1") is INADDR_NONE, which a listener binds as 255.255.255.255.
    EXPECT_NE(refusal("999.1.1.1:502").find("is not an IPv4 address"), std::string::npos);
    EXPECT_NE(refusal("::1:502").find("must be in brackets: [::1]:502"), std::string::npos);
    EXPECT_NE(refusal("[::g]:502").find("is not an IPv6 address"), std::string::npos);
    EXPECT_NE(refusal("[::1:502").find("is not an IPv6 address"), std::string::npos);
    for (const char* bad : {"0.0.0.0", "0.0.0.0:", ":502", "0.0.0.0:0", "0.0.0.0:65536", "0.0.0.0:5o2",
                            "0.0.0.0:000502"})
        EXPECT_NE(refusal(bad).find("expected HOST:PORT"), std::string::npos) << bad;
    EXPECT_NE(refusal("a b:502").find("is not a host name"), std::string::npos);
}

TEST(Endpoint, ResolvesLiteralsWithoutALookup) {
    std::string error;
    auto list = resolve_endpoint({"127.0.0.1", 1502}, error);
    ASSERT_EQ(list.size(), 1u) << error;
    EXPECT_EQ(list[0].text, "127.0.0.1:1502");
    EXPECT_EQ(list[0].family, AF_INET);
    list = resolve_endpoint({"::", 502}, error);
    ASSERT_EQ(list.size(), 1u) << error;
    EXPECT_EQ(list[0].text, "[::]:502");
    EXPECT_TRUE(resolve_endpoint({"no-such-host.invalid", 502}, error).empty());
    EXPECT_NE(error.find("does not resolve"), std::string::npos) << error;
}

}  // namespace
}  // namespace ranged
