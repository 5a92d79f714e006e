#include "dama/animate/pose_sequence.h"

#include <ATen/ATen.h>

#include "dama/body/motion.h"
#include "dama/core/error.h"
#include "dama/geometry/rotation.h"
#include "dama/io/npz.h"

namespace fs = std::filesystem;

namespace dama::animate {
namespace {

std::int64_t parse_field(const std::string& text, const std::string& field, std::int64_t fallback) {
  if (field.empty()) return fallback;
  try {
    std::size_t used = 0;
    const long long v = std::stoll(field, &used);
    if (used == field.size()) return v;
  } catch (const std::exception&) {
  }
  throw Error("--frames", "'" + text + "' is not a frame range a:b:step (integers)");
}

bool is_motion_file(const fs::path& path) {
  if (path.extension() != ".npz") return false;
  return io::read_npz(path).has("poses");
}

// Rotation taking AMASS's z-up world to SMPL-X's y-up one: (x, y, z) → (x, z, −y).
at::Tensor z_up_to_y_up() {
  return at::tensor({1.f, 0.f, 0.f, 0.f, 0.f, 1.f, 0.f, -1.f, 0.f}).view({3, 3});
}

void take_identity(body::BodyParams& frame, const body::BodyParams& avatar) {
  frame.betas = avatar.betas.clone();
  frame.expression = avatar.expression.clone();
  frame.gender = avatar.gender;
}

}  // namespace

FrameRange parse_frame_range(const std::string& text) {
  FrameRange r;
  std::vector<std::string> fields(1);
  for (char c : text) {
    if (c == ':') {
      fields.emplace_back();
    } else {
      fields.back() += c;
    }
  }
  if (fields.size() > 3) throw Error("--frames", "'" + text + "' has more than three fields");
  r.start = parse_field(text, fields[0], 0);
  if (fields.size() == 1) {
    r.stop = fields[0].empty() ? -1 : r.start + 1;
  } else {
    r.stop = parse_field(text, fields[1], -1);
  }
  if (fields.size() == 3) r.step = parse_field(text, fields[2], 1);
  if (r.start < 0 || r.step < 1 || (r.stop >= 0 && r.stop <= r.start)) {
    throw Error("--frames", "'" + text + "' must satisfy 0 ≤ a < b and step ≥ 1");
  }
  return r;
}

Translation translation_from_string(const std::string& name) {
  if (name == "relative") return Translation::kRelative;
  if (name == "none") return Translation::kNone;
  throw Error("--translation", "unknown mode '" + name + "' (relative, none)");
}

PoseSequence make_pose_sequence(std::vector<body::BodyParams> frames, double fps,
                                const body::BodyParams& avatar, const std::string& source) {
  require(!frames.empty(), source, "the sequence has no frames");
  PoseSequence s;
  s.fps = fps;
  s.source = source;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    take_identity(frames[i], avatar);
    frames[i].validate(source + ": frame " + std::to_string(i));
    s.frame_ids.push_back(static_cast<std::int64_t>(i));
  }
  s.frames = std::move(frames);
  return s;
}

PoseSequence load_pose_sequence(const fs::path& path, const SequenceOptions& o,
                                const body::BodyParams& avatar) {
  const std::string src = path.string();
  require(fs::exists(path), src, "no such pose or motion file");
  if (!is_motion_file(path)) {
    require(o.frames.start == 0, src, "a body parameter file has a single frame (frame 0)");
    return make_pose_sequence({body::read_body_params(path)}, o.fps > 0 ? o.fps : 30, avatar, src);
  }
  body::Motion motion = body::read_amass_motion(path);
  if (o.fps > 0 && std::abs(o.fps - motion.fps) > 1e-9) {
    motion = body::resample_motion(motion, o.fps);
  }
  const std::int64_t total = motion.num_frames();
  const std::int64_t stop = o.frames.stop < 0 ? total : std::min(o.frames.stop, total);
  require(o.frames.start < stop, src,
          "frame range starts at " + std::to_string(o.frames.start) + " but the motion has " +
              std::to_string(total) + " frames");
  const at::Tensor up = o.z_up ? z_up_to_y_up() : at::eye(3);
  const at::Tensor first_trans = motion.trans[o.frames.start];
  PoseSequence s;
  s.fps = motion.fps / static_cast<double>(o.frames.step);
  s.source = src;
  for (std::int64_t t = o.frames.start; t < stop; t += o.frames.step) {
    body::BodyParams f = motion.frame(t);
    f.global_orient =
        geometry::matrix_to_axis_angle(
            at::matmul(up, geometry::axis_angle_to_matrix(f.global_orient.view({1, 3}))))
            .reshape({3});
    if (o.translation == Translation::kRelative) {
      f.transl = at::matmul(up, motion.trans[t] - first_trans) + avatar.transl;
    } else {
      f.transl = avatar.transl.clone();
    }
    take_identity(f, avatar);
    f.validate(src + ": frame " + std::to_string(t));
    s.frames.push_back(std::move(f));
    s.frame_ids.push_back(t);
  }
  return s;
}

}  // namespace dama::animate
