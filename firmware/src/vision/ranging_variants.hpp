// The two ranging variants behind vision/ranging.hpp (one file each); only the factory names them.
#pragma once

#include <memory>

#include "vision/ranging.hpp"

namespace ranged {

std::unique_ptr<Ranging> make_mono_ranging(const Config& config);
std::unique_ptr<Ranging> make_stereo_ranging(const Config& config);

}  // namespace ranged
