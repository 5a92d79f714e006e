#include "dama/core/labels.h"

#include "dama/core/error.h"

namespace dama {

const std::vector<std::string>& label_names() {
  static const std::vector<std::string> names = {"background", "skin",  "hair", "shoes",
                                                 "upper",      "lower", "outer"};
  return names;
}

int label_from_name(const std::string& name, const std::string& source) {
  const auto& names = label_names();
  for (int i = 0; i < static_cast<int>(names.size()); ++i) {
    if (names[i] == name) return i;
  }
  throw Error(source, "unknown label '" + name +
                          "' (known: background, skin, hair, shoes, upper, lower, outer)");
}

const std::string& label_name(int id) {
  const auto& names = label_names();
  require(id >= 0 && id < static_cast<int>(names.size()), "label",
          "unknown label id " + std::to_string(id));
  return names[id];
}

std::array<std::uint8_t, 3> label_color(int id) {
  static const std::array<std::array<std::uint8_t, 3>, kNumLabels> colors = {{
      {0, 0, 0},
      {255, 204, 170},
      {110, 60, 20},
      {60, 60, 200},
      {220, 40, 40},
      {40, 160, 60},
      {240, 200, 40},
  }};
  require(id >= 0 && id < kNumLabels, "label", "unknown label id " + std::to_string(id));
  return colors[id];
}

const std::vector<int>& default_layer_order() {
  static const std::vector<int> order = {kSkin, kShoes, kLower, kUpper, kOuter, kHair};
  return order;
}

bool is_garment(int id) {
  return id == kShoes || id == kUpper || id == kLower || id == kOuter;
}

}  // namespace dama
