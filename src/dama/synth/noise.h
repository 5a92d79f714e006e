#pragma once
// Smooth, deterministic procedural noise for wrinkles and fabric patterns: 3D gradient noise
// (Perlin's improved noise) on a permutation table drawn from a seed, and its fractal sum.
#include <array>
#include <cstdint>

#include "dama/geometry/vec.h"

namespace dama::synth {

class GradientNoise {
 public:
  explicit GradientNoise(std::uint64_t seed);
  // Smooth noise in about [−1, 1], zero at integer lattice points, unit feature size.
  double operator()(geometry::Vec3 p) const;
  // Sum of `octaves` octaves (frequency ×2, amplitude ×gain each), normalised to about [−1, 1].
  double fractal(geometry::Vec3 p, int octaves, double gain = 0.5) const;

 private:
  std::array<std::uint8_t, 512> perm_{};
};

}  // namespace dama::synth
