#include "dama/animate/animate.h"

#include <ATen/ATen.h>
#include <ATen/core/grad_mode.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "dama/core/atomic_write.h"
#include "dama/core/error.h"
#include "dama/core/log.h"
#include "dama/core/output_lock.h"
#include "dama/core/progress.h"
#include "dama/io/image.h"
#include "dama/render/rasterize.h"

namespace fs = std::filesystem;

namespace dama::animate {
namespace {

std::string frame_stem(std::size_t i) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "frame_%05zu", i);
  return buf;
}

FrameReport frame_report(std::int64_t source_frame, const eval::PoseCheck& c,
                         std::int64_t lowered) {
  return {source_frame,
          c.body_paper.rate_percent,
          c.body_exact.rate_percent,
          c.worst_layer_offset_violation(),
          c.worst_layer_height_violation(),
          lowered,
          eval::to_json(c)};
}

Json frame_json(const FrameReport& f) {
  return {{"source_frame", f.source_frame},
          {"body_penetration_paper_percent", f.body_paper},
          {"body_penetration_exact_percent", f.body_exact},
          {"worst_layer_offset_violation_percent", f.layer_offset},
          {"worst_layer_height_violation_percent", f.layer_height},
          {"lowered_gaussians", f.lowered},
          {"detail", f.detail}};
}

FrameReport frame_from_json(const Json& j, const std::string& src) {
  FrameReport f;
  f.source_frame = json_get<std::int64_t>(j, "source_frame", src);
  f.body_paper = json_get<double>(j, "body_penetration_paper_percent", src);
  f.body_exact = json_get<double>(j, "body_penetration_exact_percent", src);
  f.layer_offset = json_get<double>(j, "worst_layer_offset_violation_percent", src);
  f.layer_height = json_get<double>(j, "worst_layer_height_violation_percent", src);
  f.lowered = json_get_or<std::int64_t>(j, "lowered_gaussians", 0, src);
  f.detail = json_get_or<Json>(j, "detail", Json::object(), src);
  return f;
}

bool ffmpeg_available() {
  return std::system("command -v ffmpeg > /dev/null 2>&1") == 0;
}

// frames/frame_%05d.png → animation.mp4 (H.264, yuv420p), through a temporary name.
std::string encode_video(const fs::path& out, double fps, std::string& note) {
  if (!ffmpeg_available()) {
    note = "ffmpeg is not on the PATH: no animation.mp4, the frames are in " +
           (out / "frames").string() + " (install ffmpeg, e.g. apt-get install ffmpeg)";
    return {};
  }
  const fs::path tmp = out / "animation.tmp.mp4", video = out / "animation.mp4";
  char rate[32];
  std::snprintf(rate, sizeof rate, "%.6g", fps);
  // Even sizes for yuv420p.
  const std::string cmd = "ffmpeg -y -loglevel error -framerate " + std::string(rate) + " -i '" +
                          (out / "frames" / "frame_%05d.png").string() +
                          "' -vf 'pad=ceil(iw/2)*2:ceil(ih/2)*2' -c:v libx264 -pix_fmt yuv420p '" +
                          tmp.string() + "'";
  if (std::system(cmd.c_str()) != 0) {
    fs::remove(tmp);
    note = "ffmpeg failed (" + cmd + "); the frames are kept as PNGs";
    return {};
  }
  fs::rename(tmp, video);
  note = "written with ffmpeg";
  return video.string();
}

}  // namespace

PosedAvatar pose_avatar(const avatar::LayeredAvatar& avatar, const model::PosedRig& posed,
                        bool keep_clear) {
  PosedAvatar out{avatar, 0};
  if (keep_clear) out.lowered = avatar::keep_clear_of_the_body(out.avatar, posed);
  return out;
}

eval::PoseCheck check_avatar_pose(const avatar::LayeredAvatar& avatar, const model::BodyRig& rig,
                                  const body::BodyParams& params) {
  const model::PosedRig posed = model::pose_rig(rig, params);
  return eval::check_pose(pose_avatar(avatar, posed).avatar, rig, posed);
}

AnimationReport animate(const avatar::LayeredAvatar& avatar, const model::BodyRig& rig,
                        const PoseSequence& seq, const AnimateOptions& o) {
  at::NoGradGuard no_grad;
  const at::Device device = render::select_device(o.device);
  require(!seq.frames.empty(), seq.source, "the sequence has no frames");
  const OutputLock lock(o.out);
  std::error_code ec;
  require(o.resume || !fs::exists(o.out, ec) || fs::is_empty(o.out, ec), o.out.string(),
          "exists already; pass --resume to continue its frames or choose another --out");
  if (o.resume) remove_stale_temporaries_in(o.out);  // frames a killed run was writing
  fs::create_directories(o.out / "frames");
  fs::create_directories(o.out / "checks");
  if (o.write_splats) fs::create_directories(o.out / "splats");
  // The framing camera keeps the first frame's distance and follows the body's centre.
  const at::Tensor first = model::pose_rig(rig, seq.frames[0]).coarse_vertices;
  auto centre = [](const at::Tensor& v) {
    return (std::get<0>(v.min(0)) + std::get<0>(v.max(0))) / 2;
  };
  const at::Tensor first_centre = centre(first);

  AnimationReport report;
  const std::size_t n = seq.frames.size();
  ProgressBar bar("animate: frames", static_cast<long>(n));
  for (std::size_t i = 0; i < n; ++i) {
    const fs::path png = o.out / "frames" / (frame_stem(i) + ".png");
    const fs::path check_path = o.out / "checks" / (frame_stem(i) + ".json");
    if (o.resume && fs::exists(png) && fs::exists(check_path)) {
      report.frames.push_back(frame_from_json(read_json(check_path), check_path.string()));
      bar.update(static_cast<long>(i + 1));
      continue;
    }
    const model::PosedRig posed = model::pose_rig(rig, seq.frames[i]);
    const PosedAvatar frame = pose_avatar(avatar, posed, o.keep_clear);
    const FrameReport f =
        frame_report(seq.frame_ids[i], eval::check_pose(frame.avatar, rig, posed), frame.lowered);
    geometry::Camera cam;
    if (!o.camera.fixed.empty()) {
      cam = o.camera.fixed[0];
    } else {
      avatar::ViewSpec view = o.camera.view;
      view.azimuth_deg += 360.0 * o.camera.orbit_turns * static_cast<double>(i) /
                          static_cast<double>(std::max<std::size_t>(n, 1));
      cam = avatar::framing_camera(first + (centre(posed.coarse_vertices) - first_centre), view,
                                   frame_stem(i) + ".png");
    }
    io::write_png(
        png,
        avatar::render_avatar(frame.avatar, posed.surface, cam, {}, {1.f, 1.f, 1.f}, device).rgb);
    if (o.write_splats) {
      avatar::export_splats(frame.avatar, posed.surface, o.out / "splats" / frame_stem(i));
    }
    write_json(check_path, frame_json(f));
    report.frames.push_back(f);
    bar.update(static_cast<long>(i + 1), {{"body %", f.body_exact}, {"layers %", f.layer_offset}});
  }
  bar.finish();
  for (const auto& f : report.frames) {
    report.worst_body_paper = std::max(report.worst_body_paper, f.body_paper);
    report.worst_body_exact = std::max(report.worst_body_exact, f.body_exact);
    report.worst_layer_offset = std::max(report.worst_layer_offset, f.layer_offset);
    report.worst_layer_height = std::max(report.worst_layer_height, f.layer_height);
  }
  if (o.video) {
    report.video = encode_video(o.out, seq.fps, report.video_note);
    if (report.video.empty()) log_warn(report.video_note);
  } else {
    report.video_note = "not requested (--no-video)";
  }
  write_json(o.out / "animation.json", to_json(report));
  return report;
}

Json to_json(const AnimationReport& r) {
  Json frames = Json::array();
  for (const auto& f : r.frames) {
    Json j = frame_json(f);
    j.erase("detail");
    frames.push_back(j);
  }
  return {{"frames", r.frames.size()},
          {"worst_body_penetration_paper_percent", r.worst_body_paper},
          {"worst_body_penetration_exact_percent", r.worst_body_exact},
          {"worst_layer_offset_violation_percent", r.worst_layer_offset},
          {"worst_layer_height_violation_percent", r.worst_layer_height},
          {"video", r.video.empty() ? Json(nullptr) : Json(r.video)},
          {"video_note", r.video_note},
          {"per_frame", frames}};
}

}  // namespace dama::animate
