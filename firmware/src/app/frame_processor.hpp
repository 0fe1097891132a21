// The frame processor: one frame in, one Report out. It holds the fault policy (nothing is "all well" before
// the first good frame; stale, lost, overrun, no calibration, a failed output), the zone decisions, the
// counting and the counts' persistence; commands from outside (ControlState) take effect at a frame boundary.
// It knows nothing of sources, threads or sinks, so a test can drive it with synthetic frames.
#pragma once

#include <memory>
#include <optional>
#include <vector>

#include "app/state_store.hpp"
#include "capture/frame.hpp"
#include "common/control.hpp"
#include "common/report.hpp"
#include "config/config.hpp"
#include "vision/image_health.hpp"
#include "vision/motion_counter.hpp"
#include "vision/ranging.hpp"
#include "zones/zone_logic.hpp"

namespace ranged {

// What the loop knows of the world around this frame.
struct FrameContext {
    bool sink_failed = false;     // an output reports failure: fault sink_failed
    std::string failed_sinks;     // which ("serial, modbus"), for the fault's cause
    uint64_t dropped_frames = 0;  // skipped by the newest-frame policy since start
    std::string camera_error;     // why the camera cannot be opened now (camera_lost's cause)
    double since_frame_ms = 0;    // idle ticks: time since the last frame (stale_frames' cause)
};

class FrameProcessor {
public:
    // `store` may be disabled (no [state] folder); `budget_ms` is the processing deadline per frame (none
    // for a recording unless configured).
    FrameProcessor(const Config& config, std::unique_ptr<Ranging> ranging, ControlState& control,
                   const StateStore& store, std::optional<double> budget_ms);

    Report process(const Frame& frame, const FrameContext& context);
    // No frame for a while (stale) or the camera is gone (lost): the last report with every output off.
    Report idle(bool stale, bool lost, const FrameContext& context);
    // The whole time one frame took, processing and outputs: overrun_frames in a row over the budget raise
    // processing_overrun on the next frame.
    void account(double total_ms);

    // The overrides restored from the state folder at start (values changed at run time, over the config's;
    // already checked): applied before the first frame.
    void apply_overrides(const Overrides& saved);
    void restore_counts(const std::vector<LineReport>& counts);
    // A saved file was refused at start (fault state_invalid until acknowledged: a count reset for the counts,
    // a zone write for the settings). `kept_aside`: the refused file was moved out of the way, so new state may
    // be saved; otherwise nothing overwrites it.
    // `why`: the refusal, for the fault's cause.
    void refuse_saved_counts(bool kept_aside, std::string why = {});
    void refuse_saved_settings(std::string why = {});
    std::vector<LineReport> counts() const;
    // Saves the counts (at exit); false and the reason when the state folder refuses.
    bool save_counts(std::string& error) const;

    const Ranging& ranging() const { return *ranging_; }
    int worst_case_confirm_frames() const;
    bool counting() const { return motion_.has_value(); }
    uint64_t frames_with_objects() const { return measured_frames_; }

private:
    void save_overrides();
    // The classes in effect: the config's with the taught ones over them (by name) or added.
    std::vector<ObjectClass> classes_with(const std::vector<ClassSetting>& taught) const;
    // A new ranging for the classes and zone regions in effect (a class taught, a stereo zone redrawn).
    // False (and the ranging in force kept) when the new one cannot be made.
    bool rebuild_ranging(const std::string& why);
    // The restored regions and lines against the first frame's size: one outside it is dropped (fault
    // state_invalid), as a write would have been refused.
    void check_overrides_against(cv::Size frame);
    bool overrides_checked_ = false;
    Overrides overrides_;
    std::vector<ClassSetting> applied_classes_;
    Config live_;  // the config in effect: the file's with the overrides (regions, lines, classes) applied
    uint32_t events_total_ = 0;  // crossings since start (Modbus event counter)
    std::optional<CrossingEvent> last_event_;  // zones whose values differ from the config's, with origin and time
    void apply_commands();
    void note_save(bool ok, const std::string& what, const std::string& error);
    FaultBits state_faults(FaultCauses& causes) const;

    Config config_;
    std::unique_ptr<Ranging> ranging_;
    std::vector<std::pair<double, double>> ranged_thresholds_;  // the zones' (distance, hysteresis) it last heard
    ControlState& control_;
    const StateStore& store_;
    std::optional<double> budget_ms_;
    ImageHealth health_;
    std::optional<MotionCounter> motion_;
    std::vector<ZoneLogic> zones_;
    uint64_t applied_version_;
    bool first_frame_done_ = false;
    bool ever_good_ = false;
    int overrun_run_ = 0;
    uint64_t processed_ = 0, measured_frames_ = 0;
    bool counts_dirty_ = false;
    bool counts_refused_ = false, counts_save_blocked_ = false, settings_refused_ = false;
    bool save_failed_ = false;  // the last save was refused by the folder: fault state_unwritable
    std::string counts_refused_why_, settings_refused_why_, save_failed_why_;
    double last_save_s_ = -1e9;
    std::vector<LineReport> last_counts_;
    Report last_;
};

}  // namespace ranged
