// One interface over mono and stereo ranging, built by one factory: the frame processor never asks which.
// A variant owns its calibration (loaded, checked against the frame size, dropped with a reason) and turns a
// frame into objects, per-zone depths, faults and stage timings.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "capture/frame.hpp"
#include "common/faults.hpp"
#include "common/report.hpp"
#include "config/config.hpp"

namespace ranged {

struct RangingResult {
    std::vector<ObjectReport> objects;                // nearest first
    std::vector<std::optional<double>> zone_depth_m;  // per config zone; set for zones the ranging measures itself
    FaultBits faults = 0;                             // corrupt_frame (a frame that does not fit), low_valid_disparity
    std::vector<StageTiming> stages;                  // its own stages, in order (mono: detect, measure)
    std::optional<std::string> misfit;                // why the frame was not measured (see Ranging::misfit)
    std::vector<std::pair<Fault, std::string>> causes;  // why each fault in `faults` is raised, where known

    // Raises `fault` with its cause.
    void raise(Fault fault, std::string why) {
        faults |= fault_bit(fault);
        causes.emplace_back(fault, std::move(why));
    }
};

class Ranging {
public:
    virtual ~Ranging() = default;
    virtual const char* kind() const = 0;  // "mono" or "stereo"
    // True when distances can be measured: a calibration is loaded and fits the frames.
    virtual bool calibrated() const = 0;
    // Why not calibrated (missing file, bad matrix, calibrated for another size); empty when calibrated.
    virtual std::string calibration_problem() const = 0;
    // One phrase for the start-up banner: which calibration, or its absence.
    virtual std::string describe() const = 0;
    // True when the config asks for distances (object classes, or zones this ranging measures): without a
    // calibration that is fault no_calibration.
    virtual bool needed() const = 0;
    // The first frame's size: a calibration made for another size is dropped (logged, no_calibration from then
    // on), a focal-only one is made for it. Called once, before the first process().
    virtual void first_frame(const Frame& frame) = 0;
    // Why this frame cannot be measured with the calibration (its size changed since the first frame, a pair
    // with one side missing); nullopt when it can. process() reports such a frame as corrupt, with this reason
    // in RangingResult::misfit.
    virtual std::optional<std::string> misfit(const Frame& frame) const = 0;
    virtual RangingResult process(const Frame& frame) = 0;
    // A zone's thresholds changed at run time (a Modbus or page write, an override restored at start): a
    // ranging that plans its work from them re-plans. Called at a frame boundary.
    virtual void zone_thresholds(size_t /*zone*/, double /*distance_m*/, double /*hysteresis_m*/) {}
    // Frames of lag the temporal filter adds (it enters the worst-case response time).
    virtual int filter_lag_frames() const = 0;
};

// Mono from [camera], stereo from [stereo]; a calibration that cannot be loaded is logged and leaves the
// ranging uncalibrated (the daemon runs with fault no_calibration, it does not refuse to start).
std::unique_ptr<Ranging> make_ranging(const Config& config);

}  // namespace ranged
