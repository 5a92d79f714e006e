#pragma once
// Colours of the synthetic avatars: fabric patterns (solid, stripes, checks, noise), skin tones
// and hair colours, all drawn deterministically from a seed.
#include <array>
#include <cstdint>
#include <string>

#include "dama/core/rng.h"
#include "dama/geometry/vec.h"
#include "dama/synth/noise.h"

namespace dama::synth {

using Rgb = std::array<double, 3>;  // linear-free display RGB in [0,1]

enum class PatternKind { kSolid, kStripes, kChecks, kNoise };
const char* pattern_name(PatternKind kind);

struct Pattern {
  PatternKind kind = PatternKind::kSolid;
  Rgb base{0.5, 0.5, 0.5};
  Rgb accent{0.9, 0.9, 0.9};
  double period = 0.05;   // metres: stripe / check repeat
  double duty = 0.5;      // stripes: fraction of a period in the accent colour
  double feature = 0.04;  // metres: noise feature size
  std::uint64_t seed = 0;
  std::string describe() const;  // e.g. "stripes navy/white 5 cm"
};

// Where a garment point sits on the body, in the coordinates patterns are drawn in.
struct PatternCoords {
  double along = 0;  // metres along the body part's axis (height on the torso, arc length on limbs)
  double around = 0;      // metres around that axis (angle × a nominal radius)
  geometry::Vec3 rest{};  // canonical (rest-pose) position
};

// Evaluates patterns; holds the noise table of one pattern seed.
class PatternSampler {
 public:
  explicit PatternSampler(const Pattern& pattern);
  Rgb operator()(const PatternCoords& where) const;

 private:
  Pattern pattern_;
  GradientNoise noise_;
  GradientNoise grain_;  // faint fabric grain on every pattern
};

// A named palette entry, for descriptions.
struct NamedColor {
  const char* name;
  Rgb rgb;
};
// Fabric colours (garments and shoes) and hair colours.
const NamedColor& fabric_color(int index);
int num_fabric_colors();
const NamedColor& hair_color(int index);
int num_hair_colors();
// The palette name closest to `rgb` (for descriptions).
std::string color_name(const Rgb& rgb);

// A skin tone: `tone` in [0,1] from light to dark, plus a small random hue/brightness jitter.
Rgb skin_tone(double tone, Rng& rng);
// Slightly jittered copy of `rgb` (brightness and saturation by up to `amount`).
Rgb jitter_color(const Rgb& rgb, double amount, Rng& rng);

}  // namespace dama::synth
