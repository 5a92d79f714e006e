#pragma once
// The poses an avatar is animated with: one body.npz / body.json, or an AMASS SMPL-X (or SMPL+H)
// motion file, cut to a frame range and resampled. The avatar keeps its own shape (betas);
// the sequence brings the pose and the translation.
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "dama/body/body_params.h"

namespace dama::animate {

// Frames start, start+step, ... < stop of the (resampled) motion; stop < 0 means the end.
struct FrameRange {
  std::int64_t start = 0;
  std::int64_t stop = -1;
  std::int64_t step = 1;
};
// "a:b:step", "a:b", "a:" or "a" (a single frame); empty fields keep the defaults.
FrameRange parse_frame_range(const std::string& text);

enum class Translation {
  kRelative,  // the motion's translation relative to its first frame, added to the avatar's
  kNone,      // the avatar's translation in every frame (motion in place)
};
Translation translation_from_string(const std::string& name);  // "relative" | "none"

struct SequenceOptions {
  FrameRange frames;
  double fps = 0;    // resample AMASS motions to this rate; 0 keeps the file's
  bool z_up = true;  // AMASS worlds are z-up: rotate them into the y-up SMPL-X frame
  Translation translation = Translation::kRelative;
};

struct PoseSequence {
  std::vector<body::BodyParams> frames;
  std::vector<std::int64_t> frame_ids;  // index of each frame in the (resampled) source
  double fps = 30;
  std::string source;
};

// A file with `poses` is an AMASS motion; anything else is read as one set of body parameters
// (read_body_params: .npz or .json). `avatar` supplies the shape, gender and base translation.
// Throws dama::Error naming the file for unreadable input, an empty range or NaN values.
PoseSequence load_pose_sequence(const std::filesystem::path& path, const SequenceOptions& options,
                                const body::BodyParams& avatar);

// From explicit frames (tests, scripted motions): the avatar's shape and gender are applied.
PoseSequence make_pose_sequence(std::vector<body::BodyParams> frames, double fps,
                                const body::BodyParams& avatar, const std::string& source);

}  // namespace dama::animate
