// ranged --propose-class: teach a colour class from an image (vision/class_proposal), printed as TOML or JSON.
#pragma once

#include "app/options.hpp"

namespace ranged {

// The exit status: 0 when the proposed class finds the object again, 1 when it does not (the proposal is
// still printed), 2 on a usage or input error (said on standard error, naming the option or file).
int run_propose_class(const Options& opt, int argc, char** argv);

}  // namespace ranged
