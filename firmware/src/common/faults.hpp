// The one fault table: the JSON record, the serial line and Modbus register 7 all use these bits.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace ranged {

enum class Fault : uint8_t {
    StaleFrames = 0,
    CameraLost = 1,
    NoCalibration = 2,
    ImageFrozen = 3,
    ImageDark = 4,
    ImageSaturated = 5,
    LowValidDisparity = 6,
    ProcessingOverrun = 7,
    SinkFailed = 8,
    CorruptFrame = 9,
    StateUnwritable = 10,
    StateInvalid = 11,
    ClassNotVisible = 12,
};

struct FaultInfo {
    Fault fault;
    const char* code;     // as in the JSON record's "faults"
    const char* meaning;  // one line for docs/faults.md and the log
};

// Order is bit order; append only, never renumber: PLC programs test these bits.
inline constexpr std::array<FaultInfo, 13> kFaultTable{{
    {Fault::StaleFrames, "stale_frames", "no new frame for [faults] stale_ms"},
    {Fault::CameraLost, "camera_lost", "the camera could not be read; it is re-opened with backoff"},
    {Fault::NoCalibration, "no_calibration", "ranging needs a calibration that is missing or invalid"},
    {Fault::ImageFrozen, "image_frozen", "[faults] frozen_frames identical frames in a row"},
    {Fault::ImageDark, "image_dark", "mean grey level below [faults] dark_level: covered or unlit"},
    {Fault::ImageSaturated, "image_saturated", "more than [faults] saturated_fraction of pixels saturated: blinded"},
    {Fault::LowValidDisparity, "low_valid_disparity", "too few valid stereo disparities in a stereo zone"},
    {Fault::ProcessingOverrun, "processing_overrun", "processing a frame took longer than the frame period"},
    {Fault::SinkFailed, "sink_failed",
     "an output (serial, Modbus, GPIO, the record file) failed; cleared when it works again"},
    {Fault::CorruptFrame, "corrupt_frame", "the last frame could not be decoded (cleared by the next good frame)"},
    {Fault::StateUnwritable, "state_unwritable",
     "the [state] folder refused a save (full, read-only); cleared by the next save that succeeds"},
    {Fault::StateInvalid, "state_invalid",
     "a saved file in [state] was refused (unreadable, damaged, out of range) and kept aside; cleared by a count "
     "reset (counts) or a zone write (settings)"},
    {Fault::ClassNotVisible, "class_not_visible",
     "the scene is too dark, too bright or too flat for an object class to be seen at all: never read as clear"},
}};

using FaultBits = uint32_t;

constexpr FaultBits fault_bit(Fault f) { return FaultBits{1} << static_cast<unsigned>(f); }

// Why each active fault is raised, by fault (empty: nothing more specific than the table's meaning).
using FaultCauses = std::array<std::string, kFaultTable.size()>;

inline void set_cause(FaultCauses& causes, Fault f, std::string why) { causes[static_cast<size_t>(f)] = std::move(why); }

// The cause of one fault: the specific one when known, else the table's meaning.
inline std::string cause_of(const FaultCauses& causes, Fault f) {
    const std::string& why = causes[static_cast<size_t>(f)];
    return why.empty() ? std::string(kFaultTable[static_cast<size_t>(f)].meaning) : why;
}

inline std::vector<std::string> fault_codes(FaultBits bits) {
    std::vector<std::string> out;
    for (const auto& info : kFaultTable) {
        if (bits & fault_bit(info.fault)) out.emplace_back(info.code);
    }
    return out;
}

}  // namespace ranged
