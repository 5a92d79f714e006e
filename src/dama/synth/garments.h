#pragma once
// Dressing a posed body: garment regions → layered, checked, coloured garment meshes.
#include <ATen/core/Tensor.h>

#include <cstdint>
#include <vector>

#include "dama/synth/body_frame.h"
#include "dama/synth/layering.h"
#include "dama/synth/subject.h"

namespace dama::synth {

struct DressOptions {
  int levels = 1;              // midpoint subdivisions of the body before cutting garments
  double layer_gap = 0.004;    // m, offset added per layer over an inner layer (before compression)
  double min_gap = 0.001;      // m, clearance every check must show
  int bridge_iterations = 20;  // rounds of concavity bridging per garment
  double clearance_use = 0.8;  // fraction of the free clearance along a normal ray a stack may use
  double max_clearance = 0.08;    // m, longest ray examined
  int projection_iterations = 0;  // projections onto the body distance level sets (0: on the ray)
  double repair_raise = 0.002;    // m, offset added around flagged vertices per repair round
  int max_repairs = 10;           // repair rounds after a failed check
  bool strict = true;  // false: keep the last attempt (with a warning) instead of throwing
};

struct DressedAvatar {
  BodyFrame body;                          // refined posed body and its fields
  at::Tensor body_vertices;                // (V,3) float32 refined posed body
  at::Tensor body_faces;                   // (F,3) int64
  at::Tensor body_colors;                  // (V,3) float32 skin colours
  std::vector<std::uint8_t> covered;       // (F) refined body faces under some garment
  std::vector<GarmentMesh> garments;       // stacking order, innermost first
  std::vector<at::Tensor> garment_colors;  // (Vg,3) float32 per garment
  LayeringCheck check;                     // the final, passing check
  int repairs = 0;                         // compression rounds it took
};

// Throws dama::Error("subject K", ...) when the garments still intersect after max_repairs rounds.
DressedAvatar dress_body(const BodySurface& body, const SubjectSpec& subject,
                         const DressOptions& options = {});

}  // namespace dama::synth
