#pragma once
// The three stages of DAMA reconstruction (paper §3.1–3.3).
#include <ATen/core/Tensor.h>

#include <string>
#include <vector>

#include "dama/avatar/layered_avatar.h"
#include "dama/model/body_rig.h"
#include "dama/recon/config.h"
#include "dama/recon/optimisation.h"
#include "dama/recon/training_data.h"

namespace dama::recon {

// What the optimisation loops read at every iteration, on the device they run on.
struct LoopInputs {
  at::Device device{at::kCPU};
  std::vector<View> train;     // the training views
  model::AnchorSurface posed;  // the posed and canonical surfaces
  model::AnchorSurface canonical;
  at::Tensor face_half_extents;  // (Ff,2) of the posed body
};

// Everything a stage needs to know about the body: the rig posed as in the data, and the same
// body in its canonical pose (for the canonical-space losses L_d and L_r). The stages' own
// tensors (and all of these) stay on the CPU; their optimisation loops run on loop.device and
// bring their results back (place_loops_on fills `loop`).
struct StageContext {
  const TrainingData* data = nullptr;
  const model::BodyRig* rig = nullptr;
  const body::BodyParams* body = nullptr;  // the body `posed` is posed in
  model::PosedRig posed;
  model::PosedRig canonical;
  std::uint64_t seed = 0;
  const Checkpointer* checkpoints = nullptr;
  int checkpoint_every = 500;
  LoopInputs loop;
};

// Copies what the loops read (ctx.data's training views, ctx.posed, ctx.canonical) to `device`.
void place_loops_on(StageContext& ctx, at::Device device);

// Stage 1: one anchored Gaussian per anchor face with K label logits (K = number of labels in
// the label set, background excluded), lifted from the 2D masks.
struct LiftedLabels {
  model::AnchoredGaussians gaussians;  // features: (F, kNumLabels − 1) logits for labels 1..6
  at::Tensor face_labels;              // (F) int64 argmax label id per anchor face
  double final_loss = 0;
};
LiftedLabels lift_labels(const StageContext& ctx, const Stage1Config& config,
                         const std::string& mean_param);

// Stage 2 on the anchor mesh: (F) labels in → cleaned labels out (also written back into
// `lifted.face_labels`). Returns the number of relabelled faces.
std::int64_t refine_face_labels(const StageContext& ctx, const Stage2Config& config,
                                LiftedLabels& lifted);

// Stage 3: per-layer geometry + appearance, then a joint refinement of garment positions (and,
// with config.joint_body, of the body's pose: *refined_body then receives it, ctx.body otherwise).
// The layers come out in the default stacking order (core/labels.h), restacked on that body.
avatar::LayeredAvatar fit_layers(const StageContext& ctx, const Stage3Config& config,
                                 const LiftedLabels& lifted,
                                 body::BodyParams* refined_body = nullptr);

// The plain 2DGS baseline (dama bench): one free surfel per anchor face × copies_garment, all in
// one layer labelled background (it has no labels), `iterations` steps of L_c (random
// background), an alpha loss against the foreground mask and L_n.
avatar::LayeredAvatar fit_plain_2dgs(const StageContext& ctx, const Stage3Config& config,
                                     int iterations);

}  // namespace dama::recon
