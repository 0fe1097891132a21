// The camera URI parsers against the schema's source_uris table, which rangecfg's checker reads: the two
// readers must refuse the same URIs with the same words.
#include <gtest/gtest.h>

#include <functional>
#include <map>

#include <nlohmann/json.hpp>

#include "capture/libcamera_source.hpp"
#include "capture/v4l2_source.hpp"
#include "config/config.hpp"

using namespace ranged;

namespace {

using Parser = std::function<bool(const std::string&, std::string&)>;

const std::map<std::string, std::pair<std::string, Parser>>& parsers() {
    static const std::map<std::string, std::pair<std::string, Parser>> p = {
        {"v4l2", {"/dev/video0", [](const std::string& s, std::string& e) { V4l2Options o; return parse_v4l2_uri(s, o, e); }}},
        {"libcamera", {"0", [](const std::string& s, std::string& e) { LibcameraOptions o; return parse_libcamera_uri(s, o, e); }}},
    };
    return p;
}

}  // namespace

TEST(SourceUris, EachSchemeTakesExactlyTheSchemaOptionsWithTheirRanges) {
    const auto schema = nlohmann::json::parse(config_schema_json()).at("source_uris");
    for (const auto& [scheme, entry] : parsers()) {
        SCOPED_TRACE(scheme);
        const auto& [head, parse] = entry;
        const auto& options = schema.at(scheme).at("options");
        std::string keys, err;
        for (size_t i = 0; i < options.size(); ++i)
            keys += (i == 0 ? "" : i + 1 == options.size() ? " or " : ", ") + options[i].at("key").get<std::string>();
        EXPECT_FALSE(parse(head + "?nosuch=1", err));
        EXPECT_EQ(err, scheme + ":" + head + "?nosuch=1: unknown option \"nosuch\"; expected " + keys);
        EXPECT_FALSE(parse("?width=640", err));
        EXPECT_EQ(err, scheme + ":?width=640: " + schema.at(scheme).at("no_head").get<std::string>());
        for (const auto& o : options) {
            const std::string key = o.at("key"), expected = o.at("expected");
            SCOPED_TRACE(key);
            auto refused = [&](const std::string& value) {
                const std::string spec = head + "?" + key + "=" + value;
                std::string e;
                return !parse(spec, e) && e == scheme + ":" + spec + ": option " + key + "=" + value + ": expected " + expected;
            };
            if (o.at("type") == "integer") {
                const long lo = o.at("min"), hi = o.at("max");
                EXPECT_TRUE(parse(head + "?" + key + "=" + std::to_string(lo), err)) << err;
                EXPECT_TRUE(parse(head + "?" + key + "=" + std::to_string(hi), err)) << err;
                EXPECT_TRUE(refused(std::to_string(lo - 1)));
                EXPECT_TRUE(refused(std::to_string(hi + 1)));
                EXPECT_TRUE(refused("1.5"));
                EXPECT_TRUE(refused(""));
            } else if (o.at("type") == "number") {
                const double lo = o.at("min"), hi = o.at("max");
                EXPECT_TRUE(parse(head + "?" + key + "=" + std::to_string(lo), err)) << err;
                EXPECT_TRUE(parse(head + "?" + key + "=" + std::to_string((lo + hi) / 2), err)) << err;
                EXPECT_TRUE(refused(std::to_string(lo - 0.5)));
                EXPECT_TRUE(refused(std::to_string(hi + 0.5)));
                EXPECT_TRUE(refused("fast"));
                EXPECT_TRUE(refused(""));
            } else {
                for (const auto& v : o.at("values")) EXPECT_TRUE(parse(head + "?" + key + "=" + v.get<std::string>(), err)) << err;
                EXPECT_TRUE(refused("nosuch"));
            }
        }
    }
}
