// A human-readable line per frame on stderr (the demo and commissioning).
#pragma once

#include "io/sink.hpp"

namespace ranged {

class ConsoleSink : public Sink {
public:
    std::string name() const override { return "console"; }
    void publish(const Report& report) override;
    SinkStats stats() const override { return stats_; }

private:
    SinkStats stats_;
};

}  // namespace ranged
