#include "dama/synth/subject.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "dama/core/error.h"
#include "dama/core/labels.h"

namespace dama::synth {
namespace {

enum class Hair { kNone, kShort, kLong };

// The garment combination of each subject (fixed), with the pattern kinds to draw.
struct Recipe {
  GarmentKind upper;
  PatternKind upper_pattern;
  GarmentKind lower;
  PatternKind lower_pattern;
  int outer;  // 0 none, 1 closed jacket, 2 open jacket
  PatternKind outer_pattern;
  Hair hair;
};

const Recipe kRecipes[kNumSubjects] = {
    {GarmentKind::kTShirt, PatternKind::kSolid, GarmentKind::kTrousers, PatternKind::kSolid, 0,
     PatternKind::kSolid, Hair::kShort},
    {GarmentKind::kLongSleeve, PatternKind::kStripes, GarmentKind::kShorts, PatternKind::kSolid, 0,
     PatternKind::kSolid, Hair::kNone},
    {GarmentKind::kTShirt, PatternKind::kChecks, GarmentKind::kTrousers, PatternKind::kNoise, 1,
     PatternKind::kSolid, Hair::kShort},
    {GarmentKind::kLongSleeve, PatternKind::kSolid, GarmentKind::kTrousers, PatternKind::kSolid, 2,
     PatternKind::kChecks, Hair::kNone},
    {GarmentKind::kTShirt, PatternKind::kStripes, GarmentKind::kShorts, PatternKind::kChecks, 0,
     PatternKind::kSolid, Hair::kLong},
    {GarmentKind::kLongSleeve, PatternKind::kNoise, GarmentKind::kTrousers, PatternKind::kStripes,
     0, PatternKind::kSolid, Hair::kShort},
    {GarmentKind::kTShirt, PatternKind::kSolid, GarmentKind::kTrousers, PatternKind::kSolid, 2,
     PatternKind::kNoise, Hair::kLong},
    {GarmentKind::kTShirt, PatternKind::kNoise, GarmentKind::kShorts, PatternKind::kSolid, 1,
     PatternKind::kStripes, Hair::kNone},
    {GarmentKind::kLongSleeve, PatternKind::kChecks, GarmentKind::kShorts, PatternKind::kNoise, 0,
     PatternKind::kSolid, Hair::kShort},
    {GarmentKind::kTShirt, PatternKind::kStripes, GarmentKind::kTrousers, PatternKind::kChecks, 0,
     PatternKind::kSolid, Hair::kLong},
};

// Draws palette indices without repetition within one subject.
class ColorPicker {
 public:
  explicit ColorPicker(Rng& rng) : rng_(rng) {}
  int pick() {
    for (;;) {
      const int i = static_cast<int>(rng_.integer(0, num_fabric_colors() - 1));
      if (std::find(used_.begin(), used_.end(), i) == used_.end()) {
        used_.push_back(i);
        return i;
      }
    }
  }

 private:
  Rng& rng_;
  std::vector<int> used_;
};

Pattern make_pattern(PatternKind kind, ColorPicker& colors, Rng& rng, std::string* main_name) {
  Pattern p;
  p.kind = kind;
  const int base = colors.pick();
  *main_name = fabric_color(base).name;
  p.base = jitter_color(fabric_color(base).rgb, 0.05, rng);
  p.accent = jitter_color(fabric_color(colors.pick()).rgb, 0.05, rng);
  p.seed = rng.engine()();
  switch (kind) {
    case PatternKind::kStripes:
      p.period = rng.uniform(0.025, 0.08);
      p.duty = rng.uniform(0.25, 0.5);
      break;
    case PatternKind::kChecks:
      p.period = rng.uniform(0.03, 0.07);
      break;
    case PatternKind::kNoise:
      p.feature = rng.uniform(0.03, 0.08);
      break;
    case PatternKind::kSolid:
      break;
  }
  return p;
}

GarmentSpec make_garment(GarmentKind kind, PatternKind pattern, ColorPicker& colors, Rng& rng) {
  GarmentSpec g;
  g.kind = kind;
  g.pattern = make_pattern(pattern, colors, rng, &g.color);
  g.wrinkle = rng.uniform(0.003, 0.006);
  g.wrinkle_scale = rng.uniform(0.04, 0.07);
  switch (kind) {
    case GarmentKind::kTShirt:
      g.offset = rng.uniform(0.006, 0.009);
      g.looseness = rng.uniform(0.008, 0.02);
      g.length = rng.uniform(0.3, 0.5);  // sleeve: fraction of the upper arm
      g.hem = rng.uniform(-0.05, 0.04);
      break;
    case GarmentKind::kLongSleeve:
      g.offset = rng.uniform(0.005, 0.008);
      g.looseness = rng.uniform(0.006, 0.015);
      g.length = rng.uniform(0.9, 0.96);  // sleeve: fraction of shoulder → wrist
      g.hem = rng.uniform(-0.05, 0.04);
      break;
    case GarmentKind::kTrousers:
      g.offset = rng.uniform(0.005, 0.008);
      g.looseness = rng.uniform(0.01, 0.03);
      g.length = rng.uniform(0.9, 0.96);  // fraction of hip → ankle
      g.hem = rng.uniform(0.0, 0.06);
      break;
    case GarmentKind::kShorts:
      g.offset = rng.uniform(0.006, 0.009);
      g.looseness = rng.uniform(0.01, 0.025);
      g.length = rng.uniform(0.45, 0.7);  // fraction of hip → knee
      g.hem = rng.uniform(0.0, 0.06);
      break;
    case GarmentKind::kJacket:
      g.offset = rng.uniform(0.02, 0.028);
      g.looseness = rng.uniform(0.01, 0.02);
      g.length = rng.uniform(0.95, 0.99);  // sleeve: fraction of shoulder → wrist
      g.hem = rng.uniform(-0.08, -0.02);
      g.wrinkle = rng.uniform(0.004, 0.007);
      break;
    case GarmentKind::kShoes:
      g.offset = 0.004;
      g.looseness = rng.uniform(0.01, 0.016);  // sole thickness
      g.length = rng.uniform(0.02, 0.07);      // metres above the ankle joint
      g.wrinkle = 0.0015;
      g.wrinkle_scale = 0.03;
      break;
    case GarmentKind::kHair:
      break;  // set by make_hair
  }
  return g;
}

GarmentSpec make_hair(Hair style, Rng& rng) {
  GarmentSpec g;
  g.kind = GarmentKind::kHair;
  const int c = static_cast<int>(rng.integer(0, num_hair_colors() - 1));
  g.color = hair_color(c).name;
  g.pattern.kind = PatternKind::kNoise;
  g.pattern.base = jitter_color(hair_color(c).rgb, 0.05, rng);
  g.pattern.accent = jitter_color(hair_color(c).rgb, 0.15, rng);
  for (double& ch : g.pattern.accent) ch = std::min(1.0, ch * 1.35 + 0.03);  // highlights
  g.pattern.feature = 0.02;
  g.pattern.seed = rng.engine()();
  g.offset = 0.004;
  g.looseness = style == Hair::kLong ? rng.uniform(0.02, 0.03) : rng.uniform(0.008, 0.015);
  g.length = style == Hair::kLong ? 1.0 : 0.0;  // 1: reaches the nape
  g.wrinkle = rng.uniform(0.002, 0.004);
  g.wrinkle_scale = 0.02;
  return g;
}

std::string cm(double metres) {
  std::ostringstream out;
  out.precision(2);
  out << std::fixed << metres * 100 << " cm";
  return out.str();
}

}  // namespace

const char* garment_kind_name(GarmentKind kind) {
  switch (kind) {
    case GarmentKind::kTShirt:
      return "t-shirt";
    case GarmentKind::kLongSleeve:
      return "long-sleeve";
    case GarmentKind::kTrousers:
      return "trousers";
    case GarmentKind::kShorts:
      return "shorts";
    case GarmentKind::kJacket:
      return "jacket";
    case GarmentKind::kShoes:
      return "shoes";
    case GarmentKind::kHair:
      return "hair";
  }
  return "?";
}

int garment_label(GarmentKind kind) {
  switch (kind) {
    case GarmentKind::kTShirt:
    case GarmentKind::kLongSleeve:
      return kUpper;
    case GarmentKind::kTrousers:
    case GarmentKind::kShorts:
      return kLower;
    case GarmentKind::kJacket:
      return kOuter;
    case GarmentKind::kShoes:
      return kShoes;
    case GarmentKind::kHair:
      return kHair;
  }
  return kBackground;
}

std::string GarmentSpec::describe() const {
  std::ostringstream out;
  out << label_name(label()) << ": " << garment_kind_name(kind);
  if (kind == GarmentKind::kJacket) out << (open_front ? " (open)" : " (closed)");
  if (kind == GarmentKind::kHair) {
    out << (length > 0.5 ? " long, " : " short, ") << color << ", volume " << cm(looseness);
  } else {
    out << ", " << pattern.describe() << ", offset " << cm(offset) << " + " << cm(looseness)
        << ", wrinkles " << cm(wrinkle);
  }
  return out.str();
}

bool SubjectSpec::has(GarmentKind kind) const {
  return find(kind) != nullptr;
}

const GarmentSpec* SubjectSpec::find(GarmentKind kind) const {
  for (const auto& g : garments) {
    if (g.kind == kind) return &g;
  }
  return nullptr;
}

std::string SubjectSpec::summary() const {
  std::ostringstream out;
  bool first = true;
  for (const auto& g : garments) {
    if (g.kind == GarmentKind::kShoes) continue;
    out << (first ? "" : " + ") << g.color << " ";
    if (g.kind != GarmentKind::kHair && g.pattern.kind != PatternKind::kSolid) {
      out << pattern_name(g.pattern.kind) << " ";
    }
    out << garment_kind_name(g.kind);
    if (g.kind == GarmentKind::kJacket) out << (g.open_front ? " (open)" : " (closed)");
    if (g.kind == GarmentKind::kHair) out << (g.length > 0.5 ? " (long)" : " (short)");
    first = false;
  }
  if (!has(GarmentKind::kHair)) out << ", no hair";
  return out.str();
}

std::string SubjectSpec::describe() const {
  std::ostringstream out;
  out.precision(2);
  out << std::fixed;
  out << "subject " << id << " (seed " << seed << "): " << summary() << "\n";
  out << "  shape: height " << height << ", girth " << girth << ", shoulders " << shoulders
      << ", hips " << hips << "\n";
  out.precision(1);
  out << "  pose: arms down " << arm_down_deg << " deg, elbows " << elbow_bend_deg
      << " deg, legs apart " << leg_spread_deg << " deg, knees " << knee_bend_deg << " deg, yaw "
      << yaw_deg << " deg\n";
  out.precision(2);
  out << "  skin tone " << skin_tone << "\n";
  for (const auto& g : garments) out << "  " << g.describe() << "\n";
  return out.str();
}

SubjectSpec make_subject(int id, std::uint64_t seed) {
  require(id >= 0 && id < kNumSubjects, "--subject",
          "subject " + std::to_string(id) + " does not exist (0.." +
              std::to_string(kNumSubjects - 1) + ")");
  const Recipe& recipe = kRecipes[id];
  Rng rng = Rng(seed).derive(static_cast<std::uint64_t>(id));
  SubjectSpec s;
  s.id = id;
  s.seed = seed;
  s.height = rng.uniform(-1, 1);
  s.girth = rng.uniform(-1, 1);
  s.shoulders = rng.uniform(-1, 1);
  s.hips = rng.uniform(-1, 1);
  s.arm_down_deg = rng.uniform(38, 52);
  s.elbow_bend_deg = rng.uniform(3, 15);
  s.leg_spread_deg = rng.uniform(1, 6);
  s.knee_bend_deg = rng.uniform(0, 5);
  s.yaw_deg = rng.uniform(-10, 10);
  s.jitter_deg.resize(63);
  for (double& j : s.jitter_deg) j = rng.normal(0, 2.0);
  s.skin_tone = rng.uniform(0, 1);
  s.skin = skin_tone(s.skin_tone, rng);

  ColorPicker colors(rng);
  s.garments.push_back(make_garment(GarmentKind::kShoes, PatternKind::kSolid, colors, rng));
  s.garments.push_back(make_garment(recipe.lower, recipe.lower_pattern, colors, rng));
  s.garments.push_back(make_garment(recipe.upper, recipe.upper_pattern, colors, rng));
  if (recipe.outer > 0) {
    GarmentSpec jacket = make_garment(GarmentKind::kJacket, recipe.outer_pattern, colors, rng);
    jacket.open_front = recipe.outer == 2;
    s.garments.push_back(jacket);
  }
  if (recipe.hair != Hair::kNone) s.garments.push_back(make_hair(recipe.hair, rng));
  return s;
}

}  // namespace dama::synth
