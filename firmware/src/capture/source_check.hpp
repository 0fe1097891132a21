// What the config checks (--check-config, start-up, SIGHUP) can know of a source URI without opening it, so
// that the checkers refuse what the daemon would refuse at start and warn of what it would start with as a fault.
#pragma once

#include <optional>
#include <string>

#include <opencv2/core/types.hpp>

namespace ranged {

struct SourceCheck {
    std::string error;                // refused at start: an unknown scheme, option or value, a recording not there
    std::string not_present;          // a camera not there now: start-up waits for it with fault camera_lost
    std::optional<cv::Size> view_px;  // the size of one view the URI asks for (half the width of an sbs: frame)
};

SourceCheck check_source_uri(const std::string& uri);

}  // namespace ranged
