// Stereo ranging (Z = f * B / d) behind the ranging interface: the StereoRanger with its calibration,
// checked against the size of every pair.
#include <cmath>
#include <cstdio>

#include "common/log.hpp"
#include "vision/mono_ranger.hpp"
#include "vision/ranging_variants.hpp"
#include "vision/stereo_calibration.hpp"
#include "vision/stereo_ranger.hpp"
#include "common/text.hpp"

namespace ranged {

namespace {

class StereoRanging : public Ranging {
public:
    explicit StereoRanging(const Config& config) : lag_frames_(MonoRanger(config.objects).filter_lag_frames()) {
        needed_ = !config.objects.empty();
        for (const auto& z : config.zones) needed_ = needed_ || z.source == ZoneSource::Stereo;
        zone_count_ = config.zones.size();
        StereoCalibration sc;
        if (load_stereo_calibration(config.stereo->calibration, sc, problem_)) {
            ranger_.emplace(*config.stereo, sc, config.objects, config.zones);
            log::info("stereo: " + sc.file + " (rms " + fixed(sc.rms_px, 3) + " px), f " + fixed(sc.focal_px(), 1) +
                      " px, baseline " + fixed(1000 * std::abs(sc.baseline_m()), 1) + " mm, minimum range " +
                      fixed(ranger_->min_range_m(), 3) + " m");
            for (const auto& line : ranger_->describe_plan()) log::info(line);
        } else {
            log::error(problem_ + " (fault no_calibration: no stereo ranging)");
        }
    }

    const char* kind() const override { return "stereo"; }
    bool calibrated() const override { return ranger_.has_value(); }
    std::string calibration_problem() const override { return calibrated() ? std::string() : problem_; }
    bool needed() const override { return needed_; }
    int filter_lag_frames() const override { return lag_frames_; }
    std::string describe() const override {
        return ranger_ ? "stereo calibration loaded (" + ranger_->calibration().file + ")" : std::string("no stereo calibration");
    }

    void first_frame(const Frame& frame) override {
        if (!ranger_) return;
        const cv::Size size = frame.image.size(), cal = ranger_->calibration().image_size;
        if (cal != size || frame.right.size() != size) {
            problem_ = "stereo.calibration: " + ranger_->calibration().file + ": calibrated for " + size_text(cal) +
                       " but the cameras give " + size_text(size);
            log::error(problem_ + " (fault no_calibration)");
            ranger_.reset();
        }
    }

    std::optional<std::string> misfit(const Frame& frame) const override {
        if (frame.right.empty()) return std::string("a frame without its right image");
        if (frame.right.size() != frame.image.size())
            return "a pair of " + size_text(frame.image.size()) + " and " + size_text(frame.right.size());
        // The maps are built for the calibrated size: a pair of another size is not one they fit.
        if (ranger_ && frame.image.size() != ranger_->calibration().image_size)
            return "a " + size_text(frame.image.size()) + " pair, calibrated for " +
                   size_text(ranger_->calibration().image_size);
        return std::nullopt;
    }

    void zone_thresholds(size_t zone, double distance_m, double hysteresis_m) override {
        if (ranger_) ranger_->set_zone_thresholds(zone, distance_m, hysteresis_m);
    }

    RangingResult process(const Frame& frame) override {
        RangingResult out;
        out.zone_depth_m.assign(zone_count_, std::nullopt);
        if ((out.misfit = misfit(frame))) {
            out.faults |= fault_bit(Fault::CorruptFrame);
            return out;
        }
        if (!ranger_) return out;
        StereoResult sr = ranger_->process(frame.image, frame.right);
        out.objects = std::move(sr.objects);
        out.zone_depth_m = std::move(sr.zone_depth_m);
        if (sr.low_valid_disparity) out.faults |= fault_bit(Fault::LowValidDisparity);
        if (!sr.not_visible.empty()) out.raise(Fault::ClassNotVisible, std::move(sr.not_visible));
        out.stages = {{"detect", sr.detect_ms}, {"rectify", sr.rectify_ms}, {"match", sr.match_ms}, {"measure", sr.measure_ms}};
        return out;
    }

private:
    std::optional<StereoRanger> ranger_;
    bool needed_ = false;
    size_t zone_count_ = 0;
    int lag_frames_ = 0;
    std::string problem_;
};

}  // namespace

std::unique_ptr<Ranging> make_stereo_ranging(const Config& config) { return std::make_unique<StereoRanging>(config); }

}  // namespace ranged
