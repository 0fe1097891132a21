// The one typed result per frame that flows from the measurers to every sink; sinks never know each other.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core/mat.hpp>
#include <opencv2/core/types.hpp>

#include "common/faults.hpp"

namespace ranged {

struct ObjectReport {
    int id = 0;
    std::string class_name;
    std::optional<double> distance_m;  // null when the object is seen but cannot be ranged
    cv::Rect bbox;                     // pixels of the (left) input image
    bool cut_off = false;              // touches the image border: its true distance may be nearer
    std::optional<double> extent_px;     // measured size along the class's dimension, undistorted pixels
    std::optional<double> extent_sd_px;  // its standard error from the spread of the edge rows
    std::optional<int> marker_id;        // method marker: the fiducial's id in its dictionary
};

struct LineReport {
    std::string name;
    uint32_t in = 0;
    uint32_t out = 0;
};

struct ZoneReport {
    std::string name;
    bool stop = false;  // kind: stop (else warn)
    bool alarm = false;
    std::optional<double> distance_m;
    bool output_on = false;  // energized: all well
};

struct StageTiming {
    const char* name;
    double ms;
};

// One crossing of a counting line: the line's count rises on the record that carries it.
struct CrossingEvent {
    int line = 0;      // index in config order
    bool in = true;    // the line's "in" direction (else "out")
    int track = 0;     // the moving object's track id
    int64_t frame = 0;  // the frame on which it crossed
};

struct Report {
    bool has_frame = true;  // false: an idle tick (no frame for a while); only state sinks (GPIO, Modbus) use it
    int64_t frame = 0;
    double time_s = 0;
    double latency_ms = 0;
    int64_t arrival_ns = 0;  // CLOCK_MONOTONIC arrival of the frame (response-time measurement)
    std::optional<double> nearest_m;
    std::vector<ObjectReport> objects;  // nearest first
    std::vector<LineReport> lines;
    std::vector<CrossingEvent> events;  // the crossings counted on this record
    uint32_t events_total = 0;          // crossings counted since start (wraps at 2^32)
    std::optional<CrossingEvent> last_event;
    std::vector<ZoneReport> zones;
    FaultBits faults = 0;
    FaultCauses fault_causes;  // for the active faults: why (the record's "fault_causes", the log, the status line)
    bool calibration_loaded = false;
    uint64_t frames_processed = 0;
    uint64_t dropped_frames = 0;  // frames the newest-frame policy skipped since start (the mailbox's count)
    std::vector<StageTiming> stages;
    // The frame (left image) the record is of, for a sink that shows it (the live view). Shared, not copied: a
    // sink that keeps it past publish() clones it.
    cv::Mat image;
    cv::Mat right;  // a stereo pair's right image, likewise (the live view's depth toggle); empty for one camera
};

}  // namespace ranged
