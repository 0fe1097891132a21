// The ranging factory: the one place where mono and stereo meet.
#include "vision/ranging.hpp"

#include "vision/ranging_variants.hpp"

namespace ranged {

std::unique_ptr<Ranging> make_ranging(const Config& config) {
    return config.stereo ? make_stereo_ranging(config) : make_mono_ranging(config);
}

}  // namespace ranged
