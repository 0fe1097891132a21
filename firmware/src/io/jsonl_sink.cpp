// JSON lines sink.
#include "io/jsonl_sink.hpp"

#include <cerrno>
#include <cstring>
#include <fcntl.h>
#include <sys/stat.h>
#include <stdexcept>
#include <unistd.h>

#include "io/record_format.hpp"
#include "common/startup_error.hpp"

namespace ranged {

JsonlSink::JsonlSink(const std::string& path, bool lossless, uint64_t max_bytes, int max_files, bool append) {
    int fd = STDOUT_FILENO;
    bool owns = false;
    Rotation rotation;
    if (path != "-") {
        rotation = Rotation{path, max_bytes, max_files};
        struct stat st{};
        if (!append && max_bytes > 0 && ::stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode) && st.st_size > 0) {
            std::string error;
            if (!LineWriter::rotate_files(rotation, error)) throw StartupError(error);
        }
        fd = ::open(path.c_str(), O_WRONLY | O_CREAT | (append ? O_APPEND : O_TRUNC) | O_CLOEXEC, 0644);
        if (fd < 0) throw StartupError(path + ": cannot open for writing: " + std::strerror(errno));
        owns = true;
    }
    writer_ = std::make_unique<LineWriter>(fd, 256, lossless, owns, rotation);
}

void JsonlSink::publish(const Report& report) { writer_->push(format_json_record(report) + "\n"); }

}  // namespace ranged
