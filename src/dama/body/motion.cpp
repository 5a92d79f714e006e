#include "dama/body/motion.h"

#include <ATen/ATen.h>

#include <cmath>

#include "dama/body/skeleton.h"
#include "dama/core/error.h"
#include "dama/geometry/rotation.h"
#include "dama/io/npz.h"

namespace dama::body {

BodyParams Motion::frame(int64_t t) const {
  require(t >= 0 && t < num_frames(), source.empty() ? "motion" : source,
          "frame " + std::to_string(t) + " is out of range (the motion has " +
              std::to_string(num_frames()) + " frames)");
  BodyParams p = from_pose165(poses[t], trans[t], betas);
  p.gender = gender;
  return p;
}

Motion read_amass_motion(const std::filesystem::path& path) {
  io::NpzReadOptions opts;
  opts.skip_object_arrays = true;
  const io::Npz npz = io::read_npz(path, opts);
  const std::string src = path.string();
  Motion m;
  m.source = src;
  require(npz.has("poses"), src, "missing array 'poses' (is this an AMASS motion file?)");
  const at::Tensor poses = npz.get("poses").to(at::kFloat);
  require(poses.dim() == 2 && poses.size(0) >= 1, src, "'poses' must be (T, 165) or (T, 156)");
  const int64_t T = poses.size(0);
  if (poses.size(1) == kPoseSize) {
    m.poses = poses.contiguous();
    m.source_layout = "smplx";
  } else if (poses.size(1) == 156) {
    // SMPL+H: global + 21 body joints (66), left hand 45, right hand 45; no jaw or eyes.
    m.poses = at::cat({poses.narrow(1, 0, 66), at::zeros({T, 9}), poses.narrow(1, 66, 90)}, 1)
                  .contiguous();
    m.source_layout = "smplh";
  } else {
    throw Error(src, "'poses' has " + std::to_string(poses.size(1)) +
                         " values per frame; expected 165 (SMPL-X) or 156 (SMPL+H)");
  }
  if (npz.has("trans")) {
    const at::Tensor trans = npz.get("trans").to(at::kFloat);
    require(trans.numel() == 3 * T, src,
            "'trans' has " + std::to_string(trans.numel()) + " values; expected (T, 3) for the " +
                std::to_string(T) + " frames of 'poses'");
    m.trans = trans.reshape({T, 3}).contiguous();
  } else {
    m.trans = at::zeros({T, 3});
  }
  m.betas = npz.has("betas") ? npz.get("betas").to(at::kFloat).reshape({-1}).contiguous()
                             : at::zeros({10});
  const char* rate_key = npz.has("mocap_frame_rate")  ? "mocap_frame_rate"
                         : npz.has("mocap_framerate") ? "mocap_framerate"
                                                      : nullptr;
  require(rate_key != nullptr, src, "missing 'mocap_frame_rate' (or 'mocap_framerate')");
  require(npz.get(rate_key).numel() == 1, src,
          std::string("'") + rate_key + "' must hold one number");
  m.fps = npz.get(rate_key).to(at::kDouble).reshape({-1})[0].item<double>();
  require(std::isfinite(m.fps) && m.fps > 0, src,
          std::string("'") + rate_key + "' must be positive");
  const auto g = npz.strings.find("gender");
  if (g != npz.strings.end()) m.gender = g->second;
  require(at::isfinite(m.poses).all().item<bool>() && at::isfinite(m.trans).all().item<bool>(), src,
          "the motion has non-finite values");
  return m;
}

Motion resample_motion(const Motion& motion, double fps) {
  require(std::isfinite(fps) && fps > 0, "fps", "the target frame rate must be positive");
  Motion out = motion;
  out.fps = fps;
  const int64_t T = motion.num_frames();
  if (T <= 1) return out;
  const int64_t n = static_cast<int64_t>(std::floor(motion.duration() * fps + 1e-9)) + 1;
  // Source position of each output frame: index i0 and fraction w.
  const at::Tensor times = at::arange(n, at::kDouble) * (motion.fps / fps);
  const at::Tensor i0 = at::clamp(at::floor(times), 0, T - 1).to(at::kLong);
  const at::Tensor i1 = at::clamp(i0 + 1, 0, T - 1);
  const at::Tensor w = (times - i0.to(at::kDouble)).clamp(0.0, 1.0).to(at::kFloat);

  const at::Tensor q = geometry::axis_angle_to_quat(motion.poses.view({T, kNumJoints, 3}));
  const at::Tensor qa = q.index_select(0, i0), qb = q.index_select(0, i1);
  const at::Tensor qs = geometry::quat_slerp(qa, qb, w.view({n, 1, 1}));
  out.poses = geometry::quat_to_axis_angle(qs).reshape({n, kPoseSize}).contiguous();
  const at::Tensor ta = motion.trans.index_select(0, i0), tb = motion.trans.index_select(0, i1);
  out.trans = (ta + (tb - ta) * w.view({n, 1})).contiguous();
  return out;
}

}  // namespace dama::body
