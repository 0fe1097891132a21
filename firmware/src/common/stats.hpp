// Order statistics of a run's per-frame times (the summary, the bench).
#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

namespace ranged {

// The nearest-rank percentile, p in [0, 1]; 0 for no samples.
inline double percentile(std::vector<double> v, double p) {
    if (v.empty()) return 0;
    std::sort(v.begin(), v.end());
    const double rank = std::ceil(p * static_cast<double>(v.size()));
    const size_t i = rank < 1 ? 0 : std::min(v.size() - 1, static_cast<size_t>(rank) - 1);
    return v[i];
}

}  // namespace ranged
