// JSON lines sink: one record per processed frame to a file or standard output.
#pragma once

#include <memory>

#include "io/line_writer.hpp"
#include "io/sink.hpp"

namespace ranged {

class JsonlSink : public Sink {
public:
    // Opens PATH (or "-" for stdout); throws StartupError with the reason at start-up only.
    JsonlSink(const std::string& path, bool lossless);
    std::string name() const override { return "jsonl"; }
    void publish(const Report& report) override;
    void finish() override { writer_->finish(); }
    SinkStats stats() const override { return writer_->stats(); }

private:
    std::unique_ptr<LineWriter> writer_;
};

}  // namespace ranged
