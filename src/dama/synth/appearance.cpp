#include "dama/synth/appearance.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <vector>

namespace dama::synth {
namespace {

const std::vector<NamedColor>& fabric_palette() {
  static const std::vector<NamedColor> palette = {
      {"navy", {0.12, 0.16, 0.32}},     {"black", {0.08, 0.08, 0.09}},
      {"white", {0.93, 0.93, 0.91}},    {"grey", {0.55, 0.56, 0.57}},
      {"charcoal", {0.25, 0.26, 0.28}}, {"denim", {0.24, 0.36, 0.55}},
      {"khaki", {0.74, 0.66, 0.47}},    {"olive", {0.36, 0.40, 0.20}},
      {"burgundy", {0.45, 0.10, 0.16}}, {"red", {0.80, 0.14, 0.14}},
      {"mustard", {0.86, 0.66, 0.16}},  {"teal", {0.10, 0.48, 0.50}},
      {"pink", {0.92, 0.60, 0.70}},     {"brown", {0.42, 0.27, 0.15}},
      {"sky", {0.52, 0.72, 0.90}},      {"forest", {0.13, 0.35, 0.20}},
      {"orange", {0.92, 0.45, 0.12}},   {"lavender", {0.66, 0.58, 0.82}},
      {"cream", {0.93, 0.88, 0.74}},    {"royal", {0.16, 0.30, 0.75}},
  };
  return palette;
}

const std::vector<NamedColor>& hair_palette() {
  static const std::vector<NamedColor> palette = {
      {"black hair", {0.06, 0.05, 0.05}},  {"dark brown hair", {0.20, 0.12, 0.07}},
      {"brown hair", {0.36, 0.22, 0.12}},  {"blond hair", {0.78, 0.63, 0.38}},
      {"auburn hair", {0.50, 0.20, 0.10}}, {"grey hair", {0.62, 0.61, 0.60}},
  };
  return palette;
}

double smoothstep(double e0, double e1, double x) {
  const double t = std::clamp((x - e0) / (e1 - e0), 0.0, 1.0);
  return t * t * (3 - 2 * t);
}

Rgb mix(const Rgb& a, const Rgb& b, double t) {
  return {a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2])};
}

// Band indicator of a periodic coordinate, with edges softened over `soft` of a period.
double band(double x, double period, double duty, double soft = 0.1) {
  const double f = x / period - std::floor(x / period);
  return smoothstep(0, soft, f) * (1 - smoothstep(duty - soft, duty, f));
}

}  // namespace

const char* pattern_name(PatternKind kind) {
  switch (kind) {
    case PatternKind::kSolid:
      return "solid";
    case PatternKind::kStripes:
      return "stripes";
    case PatternKind::kChecks:
      return "checks";
    case PatternKind::kNoise:
      return "noise";
  }
  return "?";
}

std::string Pattern::describe() const {
  std::ostringstream out;
  out << pattern_name(kind) << " " << color_name(base);
  if (kind != PatternKind::kSolid) out << "/" << color_name(accent);
  if (kind == PatternKind::kStripes || kind == PatternKind::kChecks) {
    out << " " << static_cast<int>(std::lround(period * 100)) << " cm";
  }
  return out.str();
}

PatternSampler::PatternSampler(const Pattern& pattern)
    : pattern_(pattern), noise_(pattern.seed), grain_(pattern.seed ^ 0x5bd1e995ull) {}

Rgb PatternSampler::operator()(const PatternCoords& where) const {
  const Pattern& p = pattern_;
  Rgb c = p.base;
  switch (p.kind) {
    case PatternKind::kSolid:
      break;
    case PatternKind::kStripes:
      c = mix(p.base, p.accent, band(where.along, p.period, p.duty));
      break;
    case PatternKind::kChecks: {
      // Gingham: the overlap of two stripe families is the full accent, one family half of it.
      const double a = band(where.along, p.period, 0.5), b = band(where.around, p.period, 0.5);
      c = mix(p.base, p.accent, 0.5 * (a + b));
      break;
    }
    case PatternKind::kNoise: {
      const double n = noise_.fractal((1.0 / p.feature) * where.rest, 3);
      c = mix(p.base, p.accent, smoothstep(-0.3, 0.3, n));
      break;
    }
  }
  // Fabric grain: ±4 % brightness at a few millimetres.
  const double g = 1.0 + 0.04 * grain_.fractal((1.0 / 0.012) * where.rest, 2);
  for (double& ch : c) ch = std::clamp(ch * g, 0.0, 1.0);
  return c;
}

const NamedColor& fabric_color(int index) {
  const auto& p = fabric_palette();
  return p[static_cast<std::size_t>(index) % p.size()];
}
int num_fabric_colors() {
  return static_cast<int>(fabric_palette().size());
}
const NamedColor& hair_color(int index) {
  const auto& p = hair_palette();
  return p[static_cast<std::size_t>(index) % p.size()];
}
int num_hair_colors() {
  return static_cast<int>(hair_palette().size());
}

std::string color_name(const Rgb& rgb) {
  const NamedColor* best = nullptr;
  double best_d = 1e30;
  auto consider = [&](const std::vector<NamedColor>& palette) {
    for (const auto& c : palette) {
      double d = 0;
      for (int k = 0; k < 3; ++k) d += (c.rgb[k] - rgb[k]) * (c.rgb[k] - rgb[k]);
      if (d < best_d) best_d = d, best = &c;
    }
  };
  consider(fabric_palette());
  return best ? best->name : "?";
}

Rgb skin_tone(double tone, Rng& rng) {
  static const std::vector<Rgb> anchors = {{0.96, 0.80, 0.69},
                                           {0.90, 0.69, 0.55},
                                           {0.78, 0.56, 0.41},
                                           {0.60, 0.41, 0.28},
                                           {0.40, 0.26, 0.18}};
  const double x = std::clamp(tone, 0.0, 1.0) * (anchors.size() - 1);
  const int i = std::min(static_cast<int>(x), static_cast<int>(anchors.size()) - 2);
  Rgb c = mix(anchors[i], anchors[i + 1], x - i);
  return jitter_color(c, 0.04, rng);
}

Rgb jitter_color(const Rgb& rgb, double amount, Rng& rng) {
  const double brightness = 1.0 + rng.uniform(-amount, amount);
  const double saturation = 1.0 + rng.uniform(-amount, amount) * 2;
  const double grey = (rgb[0] + rgb[1] + rgb[2]) / 3;
  Rgb out;
  for (int k = 0; k < 3; ++k) {
    out[k] = std::clamp((grey + (rgb[k] - grey) * saturation) * brightness, 0.0, 1.0);
  }
  return out;
}

}  // namespace dama::synth
