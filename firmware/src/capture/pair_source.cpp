// Pairs two sources; a frame missing on one side ends or skips the pair, never mixes.
#include "capture/pair_source.hpp"

#include <cmath>

namespace ranged {

bool PairSource::open(std::string& error) {
    absent_ = false;
    if (!left_->open(error)) {
        absent_ = left_->absent();
        return false;
    }
    if (!right_->open(error)) {
        absent_ = right_->absent();
        left_->close();
        return false;
    }
    if (left_->live() != right_->live()) {
        error = "stereo pairs a live camera only with another live camera, not with a recording";
        close();
        return false;
    }
    return true;
}

ReadStatus PairSource::read_live(Frame& frame) {
    const double half_period_s = 0.5 / fps();
    Frame l, r;
    ReadStatus a = left_->read(l);
    if (a != ReadStatus::Ok) return a;
    ReadStatus b = right_->read(r);
    if (b != ReadStatus::Ok) return b;
    // Each side delivers its newest frame; read the side that is behind until the two meet or one
    // side has gone a frame past the other (they are then not synchronised this round).
    for (int tries = 0; tries < 4 && std::abs(l.time_s - r.time_s) > half_period_s; ++tries) {
        ++unpaired_;
        if (l.time_s < r.time_s) {
            if ((a = left_->read(l)) != ReadStatus::Ok) return a;
        } else {
            if ((b = right_->read(r)) != ReadStatus::Ok) return b;
        }
    }
    if (std::abs(l.time_s - r.time_s) > half_period_s) return ReadStatus::Timeout;
    frame.index = index_++;
    frame.time_s = l.time_s;
    frame.image = std::move(l.image);
    frame.right = std::move(r.image);
    return ReadStatus::Ok;
}

ReadStatus PairSource::read(Frame& frame) {
    if (live()) return read_live(frame);
    Frame l, r;
    const ReadStatus a = left_->read(l);
    const ReadStatus b = right_->read(r);
    frame.index = l.index;
    frame.time_s = l.time_s;
    if (a == ReadStatus::Failed || b == ReadStatus::Failed) return ReadStatus::Failed;
    if (a == ReadStatus::EndOfStream || b == ReadStatus::EndOfStream) return ReadStatus::EndOfStream;
    if (a != ReadStatus::Ok || b != ReadStatus::Ok) return ReadStatus::Corrupt;
    frame.image = l.image;
    frame.right = r.image;
    return ReadStatus::Ok;
}

}  // namespace ranged
