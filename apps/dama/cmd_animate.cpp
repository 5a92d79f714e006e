// dama animate: repose an avatar with SMPL-X parameters or an AMASS motion; frames, video and
// the worst penetration over the sequence.
#include <cstdio>
#include <memory>

#include "command.h"
#include "dama/animate/animate.h"
#include "dama/core/error.h"
#include "dama/core/log.h"
#include "dama/io/dataset.h"
#include "dama/render/rasterize.h"

namespace {

struct Args {
  std::string avatar, motion, out, frames, translation = "relative", up = "z", data, camera,
                                           body_model, device;
  double fps = 0, azimuth = 0, elevation = 10, fov = 40, orbit = 0;
  int res = 512;
  bool ply = false, no_video = false, resume = false, no_clearance = false;
};

std::vector<dama::geometry::Camera> dataset_camera(const Args& a) {
  if (a.camera.empty()) return {};
  dama::require(!a.data.empty(), "--camera", "a dataset camera needs --data DIR");
  const dama::io::Dataset d = dama::io::read_dataset(a.data);
  for (const auto& v : d.views) {
    if (v.camera.name == a.camera) return {v.camera};
  }
  throw dama::Error((std::filesystem::path(a.data) / "scene.json").string(),
                    "no camera named '" + a.camera + "'");
}

void setup(CLI::App& cmd) {
  auto args = std::make_shared<Args>();
  cmd.add_option("--avatar", args->avatar, "avatar directory")->required();
  cmd.add_option("--motion", args->motion,
                 "AMASS SMPL-X motion (*_stageii.npz, `poses` (T,165)) or one body.npz/.json")
      ->required();
  cmd.add_option("--out", args->out, "output directory")->required();
  cmd.add_option("--frames", args->frames, "a:b:step of the (resampled) motion (default all)");
  cmd.add_option("--fps", args->fps, "resample the motion to this frame rate (default: keep)")
      ->check(dama::cli::finite_in(0, 1000));
  cmd.add_option("--translation", args->translation,
                 "relative (motion translation from its first frame, default) | none");
  cmd.add_option("--up", args->up, "the motion's world up axis: z (AMASS, default) | y");
  cmd.add_option("--res", args->res, "frame width and height in pixels (default 512)")
      ->check(CLI::Range(16, 8192));
  cmd.add_option("--azimuth", args->azimuth, "camera azimuth in degrees, 0 = front (default 0)");
  cmd.add_option("--elevation", args->elevation, "camera elevation in degrees (default 10)");
  cmd.add_option("--fov", args->fov, "horizontal field of view in degrees (default 40)")
      ->check(dama::cli::finite_in(1, 179));
  cmd.add_option("--orbit", args->orbit, "camera turns around the body over the sequence");
  cmd.add_option("--data", args->data, "dataset directory, for --camera");
  cmd.add_option("--camera", args->camera, "render from this dataset camera (fixed)");
  cmd.add_option("--body-model", args->body_model, "SMPL-X model file or folder (smplx avatars)");
  cmd.add_flag("--ply", args->ply, "also write each frame's splats (splats/frame_NNNNN/)");
  cmd.add_flag("--no-video", args->no_video, "do not encode animation.mp4");
  cmd.add_flag("--resume", args->resume, "keep frames already written in --out");
  cmd.add_flag("--no-clearance", args->no_clearance,
               "leave Gaussians that a pose presses into another body part where they are "
               "(default: lowered along their rays, per frame)");
  dama::cli::add_device_option(cmd, args->device, "where the frames are rendered");
  cmd.callback([args] {
    dama::render::select_device(args->device);
    const auto avatar = dama::avatar::load_avatar(args->avatar);
    dama::avatar::BodyReference body = avatar.body;
    if (!args->body_model.empty()) body.model_path = args->body_model;
    const auto rig = dama::avatar::make_rig(body, args->avatar + "/avatar.json");
    dama::avatar::check_anchors(avatar, rig, args->avatar);
    dama::require(args->up == "z" || args->up == "y", "--up", "must be z or y");
    dama::animate::SequenceOptions so;
    if (!args->frames.empty()) so.frames = dama::animate::parse_frame_range(args->frames);
    so.fps = args->fps;
    so.z_up = args->up == "z";
    so.translation = dama::animate::translation_from_string(args->translation);
    const auto seq = dama::animate::load_pose_sequence(args->motion, so, avatar.body.params);
    dama::animate::AnimateOptions o;
    o.out = args->out;
    o.camera.fixed = dataset_camera(*args);
    o.camera.view.azimuth_deg = args->azimuth;
    o.camera.view.elevation_deg = args->elevation;
    o.camera.view.fov_x_deg = args->fov;
    o.camera.view.width = o.camera.view.height = args->res;
    o.camera.orbit_turns = args->orbit;
    o.write_splats = args->ply;
    o.video = !args->no_video;
    o.resume = args->resume;
    o.keep_clear = !args->no_clearance;
    o.device = args->device;
    const auto r = dama::animate::animate(avatar, rig, seq, o);
    dama::log_info(r.frames.size(), " frames in ", args->out, "; worst frame: body penetration ",
                   r.worst_body_paper, " % (paper metric), ", r.worst_body_exact,
                   " % (exact); layers below a lower layer ", r.worst_layer_offset,
                   " % (offsets along the normal ray), ", r.worst_layer_height,
                   " % (heights above the face)");
    if (!r.video.empty()) dama::log_info("video: ", r.video);
  });
}

const dama::cli::Registration reg("animate",
                                  "repose an avatar with a body.npz or an AMASS motion: frames, "
                                  "MP4, per-frame penetration",
                                  setup);

}  // namespace
