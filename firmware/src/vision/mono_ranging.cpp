// Mono ranging (D = f * L / w) behind the ranging interface: the MonoRanger with its calibration, checked
// against the size of every frame.
#include <cstdio>

#include "common/log.hpp"
#include "vision/calibration.hpp"
#include "vision/mono_ranger.hpp"
#include "vision/ranging_variants.hpp"
#include "common/text.hpp"

namespace ranged {

namespace {

class MonoRanging : public Ranging {
public:
    explicit MonoRanging(const Config& config) : ranger_(config.objects), needed_(!config.objects.empty()) {
        if (config.camera) {
            focal_px_ = config.camera->focal_px;
            if (!config.camera->calibration.empty()) {
                MonoCalibration cal;
                if (load_mono_calibration(config.camera->calibration, cal, problem_)) {
                    calibration_ = cal;
                } else {
                    calibration_file_failed_ = true;
                    log::error(problem_ + " (fault no_calibration: no ranging)");
                }
            }
        }
        if (!calibration_ && problem_.empty()) problem_ = "no camera.calibration and no camera.focal_px";
    }

    const char* kind() const override { return "mono"; }
    bool calibrated() const override { return calibration_.has_value(); }
    std::string calibration_problem() const override { return calibrated() ? std::string() : problem_; }
    bool needed() const override { return needed_; }
    int filter_lag_frames() const override { return ranger_.filter_lag_frames(); }

    std::string describe() const override {
        if (calibration_)
            return "calibration " + calibration_->file + " (" + fixed(calibration_->reprojection_error_px, 3) + " px" +
                   (calibration_->calibration_time.empty() ? "" : ", " + calibration_->calibration_time) + ")";
        if (focal_px_) return "focal_px " + fixed(*focal_px_, 1);
        return "no calibration";
    }

    void first_frame(const Frame& frame) override {
        const cv::Size size = frame.image.size();
        if (!calibration_ && focal_px_ && !calibration_file_failed_) {
            calibration_ = focal_only_calibration(*focal_px_, size);
            problem_.clear();
        }
        if (calibration_ && calibration_->image_size != size) {
            problem_ = "camera.calibration: " + calibration_->file + ": calibrated for " +
                       size_text(calibration_->image_size) + " but the camera gives " + size_text(size);
            log::error(problem_ + " (fault no_calibration)");
            calibration_.reset();
        }
        ranger_.set_calibration(calibration_);
    }

    std::optional<std::string> misfit(const Frame& frame) const override {
        // A distance from a calibration made for another size would be wrong by the size ratio.
        if (calibration_ && frame.image.size() != calibration_->image_size)
            return "a " + size_text(frame.image.size()) + " frame, calibrated for " + size_text(calibration_->image_size);
        return std::nullopt;
    }

    RangingResult process(const Frame& frame) override {
        RangingResult out;
        if ((out.misfit = misfit(frame))) {
            out.faults |= fault_bit(Fault::CorruptFrame);
            return out;
        }
        if (!needed_) return out;
        MonoTimings mt;
        out.objects = ranger_.process(frame.image, &mt);
        // A class that this light cannot show is never "clear": the fault de-energizes every output.
        if (!ranger_.not_visible().empty()) out.raise(Fault::ClassNotVisible, ranger_.not_visible());
        out.stages = {{"detect", mt.detect_ms}, {"measure", mt.measure_ms}};
        return out;
    }

private:
    MonoRanger ranger_;
    bool needed_;
    std::optional<MonoCalibration> calibration_;
    std::optional<double> focal_px_;
    std::string problem_;
    bool calibration_file_failed_ = false;  // a named file that did not load: focal_px does not stand in for it
};

}  // namespace

std::unique_ptr<Ranging> make_mono_ranging(const Config& config) { return std::make_unique<MonoRanging>(config); }

}  // namespace ranged
