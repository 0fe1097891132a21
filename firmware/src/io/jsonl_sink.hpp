// JSON lines sink: one record per processed frame to a file or standard output.
#pragma once

#include <memory>

#include "io/line_writer.hpp"
#include "io/sink.hpp"

namespace ranged {

class JsonlSink : public Sink {
public:
    // Opens PATH (or "-" for stdout); throws StartupError with the reason at start-up only. A file is rotated
    // when it would pass max_bytes (0: never), keeping max_files files in all; a file left by the last run
    // is rotated away at start rather than truncated; after a reload (`append`) it is continued.
    JsonlSink(const std::string& path, bool lossless, uint64_t max_bytes, int max_files, bool append);
    std::string name() const override { return "jsonl"; }
    void publish(const Report& report) override;
    void finish() override { writer_->finish(); }
    SinkStats stats() const override { return writer_->stats(); }

private:
    std::unique_ptr<LineWriter> writer_;
};

}  // namespace ranged
