// JSON lines sink.
#include "io/jsonl_sink.hpp"

#include <cerrno>
#include <cstring>
#include <fcntl.h>
#include <stdexcept>
#include <unistd.h>

#include "io/record_format.hpp"
#include "common/startup_error.hpp"

namespace ranged {

JsonlSink::JsonlSink(const std::string& path, bool lossless) {
    int fd = STDOUT_FILENO;
    bool owns = false;
    if (path != "-") {
        fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
        if (fd < 0) throw StartupError(path + ": cannot open for writing: " + std::strerror(errno));
        owns = true;
    }
    writer_ = std::make_unique<LineWriter>(fd, 256, lossless, owns);
}

void JsonlSink::publish(const Report& report) { writer_->push(format_json_record(report) + "\n"); }

}  // namespace ranged
