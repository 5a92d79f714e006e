#pragma once
// Every metric of the paper for one avatar against one dataset (test views and, when present,
// the ground truth under gt/): image quality, Chamfer distance, penetration, layer order and
// segmentation. The result is JSON and a Markdown table.
#include <filesystem>
#include <map>
#include <optional>
#include <string>

#include "dama/avatar/layered_avatar.h"
#include "dama/core/json.h"
#include "dama/eval/body_error.h"
#include "dama/eval/metrics.h"
#include "dama/eval/offset_error.h"

namespace dama::eval {

struct EvalOptions {
  std::string lpips_model;  // TorchScript LPIPS module: forward(a, b) with (1,3,H,W) in [−1,1]
  std::string body_model_path;       // overrides the avatar's SMPL-X path when set
  std::string renders_dir;           // when set: <view>_rgb.png and <view>_labels.png per test view
  std::string offset_histogram_png;  // when set and gt/ has layer meshes: offset-error histograms
  std::string device = "auto";       // where the test views are rendered (render::select_device)
};

struct LayerMetrics {
  std::optional<ChamferResult> chamfer;  // vs gt/samples_<label>.ply (the whole layer)
  // vs gt/visible_<label>.ply: the part of the layer a view sees, as a scan of the dressed
  // subject holds it (a garment's part under another one is in `chamfer` only).
  std::optional<ChamferResult> chamfer_visible;
  double order_violation_percent = 0;  // Gaussians below a lower layer's on the same face
  std::optional<OffsetError> offset;   // vs gt/<label>.ply when present
  std::int64_t gaussians = 0;
};

struct EvalResult {
  int test_views = 0;
  double psnr = 0, ssim = 0;
  // Where the image error lies: near the true silhouette or not (views with a mask).
  std::optional<SilhouetteError> silhouette;
  std::optional<double> lpips;           // only with EvalOptions::lpips_model
  std::optional<ChamferResult> chamfer;  // all Gaussians vs gt/samples_full.ply
  PenetrationResult penetration_paper, penetration_exact;
  double miou = 0, macc = 0, mf1 = 0;
  // Per label 1..6 of the test views' confusion: IoU (NaN where the label never occurs) and the
  // true pixels (a label of a few pixels weighs as much in mIoU as one of thousands).
  std::vector<double> iou_per_class;
  std::vector<int64_t> truth_pixels_per_class;
  std::map<std::string, LayerMetrics> layers;  // by layer name
  std::optional<OffsetError> garment_offset;   // shoes, upper, lower, outer layers together
  // The avatar's anchor-face labels after stages 1 and 2 vs gt/face_labels.npy (mIoU, 1..6).
  std::optional<double> face_miou_stage1, face_miou_stage2;
  // The body fit given to reconstruct and the avatar's (refined) body vs gt/body.npz; `refined`
  // only when the avatar refined its body.
  std::optional<BodyError> body_given, body_refined;
};

// The means of each layer's Gaussians that the Chamfer distance compares with the true layers:
// (N_i,3) per layer, in the avatar's order. A skin layer's Gaussians on faces that another layer
// covers are the hidden body under the garments (the authors' "body Gaussians", excluded from
// their Chamfer distance) and are left out. A face is covered when the other layers' Gaussians
// anchored to it let less than half of the light through, Π (1 − α) < ½: where the fit has made a
// garment transparent, the skin under it is what the avatar shows.
std::vector<at::Tensor> chamfer_means(const avatar::LayeredAvatar& avatar,
                                      const model::AnchorSurface& surface);

// Renders the avatar in its own body pose from every test view of the dataset at the data's
// resolution, composited on white, and compares.
EvalResult evaluate(const avatar::LayeredAvatar& avatar, const std::filesystem::path& data,
                    const EvalOptions& options = {});

Json to_json(const EvalResult& result);
std::string to_markdown(const EvalResult& result);

}  // namespace dama::eval
