// Teach from an image: a colour class proposed from a box drawn around the object, checked by detecting with it.
// The daemon owns the proposal so that the live view can use it on a board without the host tool.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "common/report.hpp"
#include "config/config.hpp"

namespace ranged {

struct ProposalRequest {
    cv::Rect box;                         // around the object, pixels of the image
    double size_m = 0;                    // the object's size along the class's dimension
    std::optional<double> other_size_m;  // its other side: with it a rectangle or ellipse is proposed as such
    std::string name = "object";
};

struct ProposedDetection {
    cv::Rect bbox;
    double iou = 0;  // with the object's own outline box
    std::optional<double> extent_px;
};

struct ClassProposal {
    ObjectClass cls;
    cv::Rect outline_box;             // the object's outline found in the box (GrabCut), its bounding box
    double object_fraction = 0;       // the outline's area over the box's
    double paint_fraction = 0;        // share of the outline in the proposed colour ranges
    double surroundings_matched = 0;  // share of the pixels around the object the ranges would also take
    double outline_fill = 0;          // outline area over its turned rectangle's
    std::string outline_shape;        // rectangle, ellipse or any: what the outline looks like
    double outline_aspect = 1;        // its turned rectangle's long side over its short one
    std::vector<ProposedDetection> detected;  // what the class then finds in the image, best match first
    bool found = false;               // the best match covers the outline (IoU at least 0.5)
    std::vector<std::string> notes;   // what a user should know (a shape not proposed, and why)
};

// False and `error` (naming the option) when the box is unusable or its object cannot be told by colour.
bool propose_class(const cv::Mat& bgr, const ProposalRequest& request, ClassProposal& out, std::string& error);

// The proposal as a TOML [[object]] table with its findings as comments above it.
std::string proposal_toml(const ClassProposal& p, const std::string& command_line);

}  // namespace ranged
