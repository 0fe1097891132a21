// The bodies of the web page's writes (docs/http.md), read and checked apart from the server, so that the
// fuzzer drives exactly what a request reaches: each reader takes the body's bytes and either fills its
// write, every value within the write rules, or says what is wrong (the HTTP status and the key).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <opencv2/core/types.hpp>

#include "common/control.hpp"
#include "vision/class_proposal.hpp"

namespace ranged {

struct WriteRefusal {
    int status = 400;     // 400 a bad body; 409 not possible now (no frame yet: the image size is not known)
    std::string message;  // names the key and what was expected
};

struct ZoneWrite {
    std::optional<double> distance_m, hysteresis_m;
    std::optional<std::vector<PointPx>> region_px;
};
// `now`: the zone's setting in force (the new thresholds are checked together with it); `image`: the frames'
// size, empty before the first.
std::optional<WriteRefusal> read_zone_write(const std::string& body, const ZoneSetting& now, cv::Size image,
                                            ZoneWrite& out);

struct LineWrite {
    PointPx from_px, to_px;
};
std::optional<WriteRefusal> read_line_write(const std::string& body, cv::Size image, LineWrite& out);

std::optional<WriteRefusal> read_proposal_request(const std::string& body, ProposalRequest& out);

// `name`: the class named in the path.
std::optional<WriteRefusal> read_class_write(const std::string& body, const std::string& name, ClassSetting& out);

std::optional<WriteRefusal> read_camera_write(const std::string& body, CameraSetting& out);

}  // namespace ranged
