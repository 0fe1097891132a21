// Console sink: one line per frame, for a person watching.
#include "io/console_sink.hpp"

#include <cstdio>
#include <string>

namespace ranged {

void ConsoleSink::publish(const Report& r) {
    std::string zones;
    for (const auto& z : r.zones) zones += " " + z.name + "=" + (z.alarm ? "ALARM" : "clear") + (z.output_on ? "/on" : "/off");
    std::string lines;
    for (const auto& l : r.lines) lines += " " + l.name + " in " + std::to_string(l.in) + " out " + std::to_string(l.out);
    std::string faults;
    for (const auto& f : fault_codes(r.faults)) faults += " " + f;
    char head[96];
    if (r.nearest_m) {
        std::snprintf(head, sizeof head, "frame %5lld  t %7.3f s  nearest %6.3f m  objects %zu", static_cast<long long>(r.frame),
                      r.time_s, *r.nearest_m, r.objects.size());
    } else {
        std::snprintf(head, sizeof head, "frame %5lld  t %7.3f s  nearest   --    objects %zu", static_cast<long long>(r.frame),
                      r.time_s, r.objects.size());
    }
    std::fprintf(stderr, "%s |%s |%s |%s\n", head, zones.empty() ? " -" : zones.c_str(), lines.empty() ? " -" : lines.c_str(),
                 faults.empty() ? " ok" : faults.c_str());
    ++stats_.written;
}

}  // namespace ranged
