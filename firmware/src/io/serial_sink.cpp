// Serial report line. The rate limit runs on frame time, like everything else in the pipeline.
#include "io/serial_sink.hpp"

#include <stdexcept>

#include "io/record_format.hpp"
#include "io/serial_port.hpp"
#include "common/startup_error.hpp"

namespace ranged {

SerialSink::SerialSink(const SerialConfig& config, bool lossless) : config_(config) {
    std::string error;
    const int fd = open_serial_port(config, error);
    if (fd < 0) throw StartupError(error);
    writer_ = std::make_unique<LineWriter>(fd, static_cast<size_t>(config.queue_lines), lossless, true);
}

void SerialSink::publish(const Report& r) {
    // A record with a crossing is always sent: its event would be lost with the skipped line.
    if (config_.interval_ms > 0 && r.events.empty() && (r.time_s - last_sent_s_) * 1000.0 < config_.interval_ms - 1e-6)
        return;
    last_sent_s_ = r.time_s;
    writer_->push(config_.format == "jsonl" ? format_json_record(r) + "\r\n" : format_ascii_sentence(r));
}

}  // namespace ranged
