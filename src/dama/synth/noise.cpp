#include "dama/synth/noise.h"

#include <cmath>
#include <numeric>

#include "dama/core/rng.h"

namespace dama::synth {
namespace {

double fade(double t) {
  return t * t * t * (t * (t * 6 - 15) + 10);
}
double lerp(double t, double a, double b) {
  return a + t * (b - a);
}

// Dot product of one of 12 edge gradients with (x, y, z).
double grad(int hash, double x, double y, double z) {
  const int h = hash & 15;
  const double u = h < 8 ? x : y;
  const double v = h < 4 ? y : (h == 12 || h == 14 ? x : z);
  return ((h & 1) ? -u : u) + ((h & 2) ? -v : v);
}

}  // namespace

GradientNoise::GradientNoise(std::uint64_t seed) {
  std::array<int, 256> p{};
  std::iota(p.begin(), p.end(), 0);
  Rng rng(seed);
  // Fisher–Yates with our own index draw (std::shuffle's algorithm is not pinned down).
  for (int i = 255; i > 0; --i) {
    const int j = static_cast<int>(rng.engine()() % static_cast<std::uint64_t>(i + 1));
    std::swap(p[i], p[j]);
  }
  for (int i = 0; i < 512; ++i) perm_[i] = static_cast<std::uint8_t>(p[i & 255]);
}

double GradientNoise::operator()(geometry::Vec3 q) const {
  const double fx = std::floor(q.x), fy = std::floor(q.y), fz = std::floor(q.z);
  const int X = static_cast<int>(fx) & 255, Y = static_cast<int>(fy) & 255,
            Z = static_cast<int>(fz) & 255;
  const double x = q.x - fx, y = q.y - fy, z = q.z - fz;
  const double u = fade(x), v = fade(y), w = fade(z);
  const auto& P = perm_;
  const int A = P[X] + Y, AA = P[A] + Z, AB = P[A + 1] + Z;
  const int B = P[X + 1] + Y, BA = P[B] + Z, BB = P[B + 1] + Z;
  return lerp(
      w,
      lerp(v, lerp(u, grad(P[AA], x, y, z), grad(P[BA], x - 1, y, z)),
           lerp(u, grad(P[AB], x, y - 1, z), grad(P[BB], x - 1, y - 1, z))),
      lerp(v, lerp(u, grad(P[AA + 1], x, y, z - 1), grad(P[BA + 1], x - 1, y, z - 1)),
           lerp(u, grad(P[AB + 1], x, y - 1, z - 1), grad(P[BB + 1], x - 1, y - 1, z - 1))));
}

double GradientNoise::fractal(geometry::Vec3 p, int octaves, double gain) const {
  double sum = 0, amplitude = 1, norm = 0, frequency = 1;
  for (int o = 0; o < octaves; ++o) {
    sum += amplitude * (*this)(frequency * p + geometry::Vec3{17.1 * o, 5.3 * o, 11.7 * o});
    norm += amplitude;
    amplitude *= gain;
    frequency *= 2;
  }
  return norm > 0 ? sum / norm : 0;
}

}  // namespace dama::synth
