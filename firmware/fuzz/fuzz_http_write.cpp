// libFuzzer target: any bytes as the body of each of the web page's writes must be taken, every value within
// the write rules, or refused with a status and a reason; never a crash, never a value past the rules.
#include <cstddef>
#include <cstdint>
#include <string>

#include "io/http_writes.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string body(reinterpret_cast<const char*>(data), size);
    const cv::Size image(640, 480);
    auto refused_well = [](const ranged::WriteRefusal& r) {
        if (r.message.empty() || (r.status != 400 && r.status != 409)) __builtin_trap();
    };

    ranged::ZoneWrite zone;
    if (auto r = ranged::read_zone_write(body, ranged::ZoneSetting{"stop", 0.8, 0.05}, image, zone)) {
        refused_well(*r);
    } else {
        ranged::ZoneSetting next{"stop", zone.distance_m.value_or(0.8), zone.hysteresis_m.value_or(0.05)};
        if (ranged::zone_setting_problem(next)) __builtin_trap();
        if (zone.region_px && ranged::region_problem(*zone.region_px, image.width, image.height)) __builtin_trap();
    }
    ranged::LineWrite line;
    if (auto r = ranged::read_line_write(body, image, line)) refused_well(*r);
    else if (ranged::line_problem(line.from_px, line.to_px, image.width, image.height)) __builtin_trap();

    ranged::ProposalRequest proposal;
    if (auto r = ranged::read_proposal_request(body, proposal)) refused_well(*r);
    else if (!(proposal.size_m >= 0.001 && proposal.size_m <= 100)) __builtin_trap();

    ranged::ClassSetting cls;
    if (auto r = ranged::read_class_write(body, "taught", cls)) refused_well(*r);
    else if (ranged::class_setting_problem(cls)) __builtin_trap();

    ranged::CameraSetting camera;
    if (auto r = ranged::read_camera_write(body, camera)) refused_well(*r);
    else if (ranged::camera_setting_problem(camera)) __builtin_trap();
    return 0;
}
