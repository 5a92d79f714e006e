#pragma once
// The synthetic subjects: body shape, pose, skin, garments with their styles and colours.
// Subject k's garment combination is fixed (a table, so every combination the benchmark needs
// is present); shape, pose, colours and patterns are drawn from the seed.
#include <cstdint>
#include <string>
#include <vector>

#include "dama/synth/appearance.h"

namespace dama::synth {

enum class GarmentKind { kTShirt, kLongSleeve, kTrousers, kShorts, kJacket, kShoes, kHair };
const char* garment_kind_name(GarmentKind kind);
int garment_label(GarmentKind kind);  // core/labels.h id: upper, lower, outer, shoes, hair

struct GarmentSpec {
  GarmentKind kind = GarmentKind::kTShirt;
  Pattern pattern;
  std::string color;            // palette name of the main colour
  double offset = 0.008;        // metres from the body (before layering) where the fit is tight
  double looseness = 0.01;      // metres of extra offset at hems / flare / volume
  double wrinkle = 0.004;       // metres, wrinkle amplitude
  double wrinkle_scale = 0.05;  // metres, wrinkle feature size
  double length = 1.0;  // kind-specific: sleeve/leg coverage fraction, shoe height, hair length
  double hem =
      0.0;  // upper, outer: hem height above the hip joints; lower: waist above the pelvis joint
  bool open_front = false;  // jackets

  int label() const { return garment_label(kind); }
  std::string describe() const;
};

struct SubjectSpec {
  int id = 0;
  std::uint64_t seed = 0;
  // Built-in body shape, each about in [−1, 1] (0 = neutral): height, girth, shoulder width,
  // hip width (mapped onto the body model's shape parameters by the scene builder).
  double height = 0, girth = 0, shoulders = 0, hips = 0;
  // Pose around the A-pose, degrees.
  double arm_down_deg = 45;  // shoulders lowered from the T-pose
  double elbow_bend_deg = 8;
  double leg_spread_deg = 3;  // hips abducted
  double knee_bend_deg = 2;
  double yaw_deg = 0;              // whole-body turn about the vertical axis
  std::vector<double> jitter_deg;  // small per-axis perturbations of the 21 body joints (63)
  double skin_tone = 0.3;          // 0 light … 1 dark
  Rgb skin{0.9, 0.7, 0.55};
  std::vector<GarmentSpec> garments;  // in stacking order, innermost first

  bool has(GarmentKind kind) const;
  const GarmentSpec* find(GarmentKind kind) const;
  std::string summary() const;   // one line: garments and styles
  std::string describe() const;  // several lines: shape, pose, skin, each garment
};

constexpr int kNumSubjects = 10;
// Subject `id` in [0, kNumSubjects) for `seed` (the default seed is 0).
SubjectSpec make_subject(int id, std::uint64_t seed = 0);

}  // namespace dama::synth
