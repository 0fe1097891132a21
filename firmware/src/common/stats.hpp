// Order statistics of a run's per-frame times (the summary, the bench).
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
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

// Percentiles of a stream of durations in bounded memory, for a run of any length: log-spaced bins from
// 1 us to 100 s, each 1 % wider than the last, so a percentile is the nearest-rank sample within 1 % (and
// exact at the smallest and largest sample). Keeping every frame's time instead cost 8 bytes a frame per
// stage: about 50 MB per million frames of a daemon that runs for months.
class DurationHistogram {
public:
    void add(double ms) {
        if (!(ms == ms)) return;  // NaN
        ++count_;
        min_ = count_ == 1 ? ms : std::min(min_, ms);
        max_ = count_ == 1 ? ms : std::max(max_, ms);
        ++bins_[bin(ms)];
        sum_ += ms;
    }
    uint64_t count() const { return count_; }
    double mean() const { return count_ ? sum_ / static_cast<double>(count_) : 0; }
    // The nearest-rank percentile, p in [0, 1]; 0 for no samples.
    double percentile(double p) const {
        if (count_ == 0) return 0;
        const double rank_d = std::ceil(p * static_cast<double>(count_));
        const uint64_t rank = rank_d < 1 ? 1 : std::min<uint64_t>(count_, static_cast<uint64_t>(rank_d));
        if (rank == 1) return min_;
        if (rank == count_) return max_;
        uint64_t seen = 0;
        for (size_t i = 0; i < bins_.size(); ++i) {
            seen += bins_[i];
            if (seen >= rank) return std::clamp(kMinMs * std::pow(kRatio, static_cast<double>(i) + 0.5), min_, max_);
        }
        return max_;
    }

private:
    static constexpr double kMinMs = 1e-3, kMaxMs = 1e5, kRatio = 1.01;
    static size_t bin(double ms) {
        if (ms <= kMinMs) return 0;
        const double i = std::floor(std::log(ms / kMinMs) / std::log(kRatio));
        return std::min(kBins - 1, static_cast<size_t>(i));
    }
    static constexpr size_t kBins = 1852;  // ceil(ln(kMaxMs / kMinMs) / ln(kRatio))
    std::array<uint64_t, kBins> bins_{};
    uint64_t count_ = 0;
    double min_ = 0, max_ = 0, sum_ = 0;
};

}  // namespace ranged
