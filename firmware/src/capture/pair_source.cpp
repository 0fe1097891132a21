// Pairs two recordings frame by frame; a frame missing on one side ends or skips the pair, never mixes.
#include "capture/pair_source.hpp"

namespace ranged {

bool PairSource::open(std::string& error) {
    if (!left_->open(error)) return false;
    if (!right_->open(error)) return false;
    if (left_->live() || right_->live()) {
        // Live pairs need driver-timestamp pairing (half a frame period), which the V4L2 source will bring.
        error = "stereo from two live cameras is not in this build; use one side-by-side source (sbs:)";
        return false;
    }
    return true;
}

ReadStatus PairSource::read(Frame& frame) {
    Frame l, r;
    const ReadStatus a = left_->read(l);
    const ReadStatus b = right_->read(r);
    frame.index = l.index;
    frame.time_s = l.time_s;
    if (a == ReadStatus::EndOfStream || b == ReadStatus::EndOfStream) return ReadStatus::EndOfStream;
    if (a != ReadStatus::Ok || b != ReadStatus::Ok) return ReadStatus::Corrupt;
    frame.image = l.image;
    frame.right = r.image;
    return ReadStatus::Ok;
}

}  // namespace ranged
