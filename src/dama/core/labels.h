#pragma once
// The label set (DESIGN.md §3): ids, names and default display colours. 0 is background.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace dama {

enum Label : int {
  kBackground = 0,
  kSkin = 1,
  kHair = 2,
  kShoes = 3,
  kUpper = 4,
  kLower = 5,
  kOuter = 6
};
constexpr int kNumLabels = 7;

const std::vector<std::string>& label_names();  // indexed by id
// The id of a label name ("upper"); throws dama::Error(source, "unknown label ...") otherwise.
int label_from_name(const std::string& name, const std::string& source);
const std::string& label_name(int id);
// Shoes, upper, lower and outer: the layers that stand off the body.
bool is_garment(int id);
// Default display colour, RGB 0..255.
std::array<std::uint8_t, 3> label_color(int id);
// Default stacking order from the body outwards: skin, shoes, lower, upper, outer, hair.
const std::vector<int>& default_layer_order();

}  // namespace dama
