#pragma once
// Animating a layered avatar (DAMA §3.5): for each pose the body is posed by LBS, the anchor
// surface (and δ_min) recomputed, and every layer placed by its own anchored parameters, so the
// layers keep their faces, their order and their offsets. Each frame is rendered, checked for
// body and inter-layer penetration, and optionally exported as splats.
#include <filesystem>
#include <string>
#include <vector>

#include "dama/animate/pose_sequence.h"
#include "dama/avatar/avatar_render.h"
#include "dama/core/json.h"
#include "dama/eval/layer_checks.h"
#include "dama/geometry/camera.h"

namespace dama::animate {

struct CameraOptions {
  // Fixed cameras (a dataset's, say) when set; otherwise a framing camera per frame that follows
  // the body, turning by orbit_turns × 360° over the sequence.
  std::vector<geometry::Camera> fixed;
  avatar::ViewSpec view;
  double orbit_turns = 0;
};

struct AnimateOptions {
  std::filesystem::path out;  // frames/, splats/, checks/, animation.json, animation.mp4
  CameraOptions camera;
  bool write_splats = false;  // splats/frame_NNNNN.ply
  bool video = true;          // animation.mp4 through ffmpeg when it is on the PATH
  bool resume = false;        // skip frames whose PNG and check are already written
  bool keep_clear = true;     // lower, per frame, what a pose presses into another body part
  // Where the frames are rendered (render::select_device); posing and checks run on the CPU.
  std::string device = "auto";
};

struct FrameReport {  // NOLINT(bugprone-exception-escape): Json() allocates
  std::int64_t source_frame = 0;
  double body_paper = 0, body_exact = 0;      // % of Gaussians inside the body
  double layer_offset = 0, layer_height = 0;  // worst layer, % (see eval::LayerOrderCheck)
  std::int64_t lowered = 0;                   // Gaussians lowered to keep them out of the body
  Json detail;                                // eval::to_json(PoseCheck)
};

struct AnimationReport {
  std::vector<FrameReport> frames;
  std::string video;  // path of the MP4, empty when none was written
  std::string video_note;
  // Worst frame values over the sequence (%).
  double worst_body_paper = 0, worst_body_exact = 0, worst_layer_offset = 0, worst_layer_height = 0;
};

// The avatar as one pose shows it: where the pose presses a Gaussian into another body part (legs
// closing, an arm against the torso), that Gaussian is lowered along its own ray until it is
// outside (avatar::keep_clear_of_the_body; `keep_clear` false: the avatar as it is). Offsets are
// otherwise the avatar's own; the input is not modified.
struct PosedAvatar {
  avatar::LayeredAvatar avatar;
  std::int64_t lowered = 0;
};
PosedAvatar pose_avatar(const avatar::LayeredAvatar& avatar, const model::PosedRig& posed,
                        bool keep_clear = true);

// Checks one pose without rendering: the avatar posed by `params`, kept clear of the body as
// animate() does (tests, transfer reports).
eval::PoseCheck check_avatar_pose(const avatar::LayeredAvatar& avatar, const model::BodyRig& rig,
                                  const body::BodyParams& params);

AnimationReport animate(const avatar::LayeredAvatar& avatar, const model::BodyRig& rig,
                        const PoseSequence& sequence, const AnimateOptions& options);

Json to_json(const AnimationReport& report);

}  // namespace dama::animate
