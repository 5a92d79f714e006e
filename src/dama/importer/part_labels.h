#pragma once
// Which garment layer each part (or face) of an imported subject is: rules from a parts map,
// a per-face label array, or name heuristics, with the reason for every decision.
//
// parts.json: an ordered list of rules; the first rule that matches a part wins. A rule has a
// "label" (a label name, not "background") and one or more of "node", "mesh", "material": glob
// patterns (*, ?, [..], case-insensitive) that must all match the part's names, e.g.
//   [{"material": "Skin*", "label": "skin"}, {"node": "*Torso*", "label": "upper"}]
// A part that no rule matches is an error listing every unmatched part, unless ignored.
//
// A .npy file instead: one label id per face (any integer dtype), faces in the order the mesh is
// read (SubjectMesh::parts in order, each part's faces in file order).
//
// Without a map, the names (node, mesh, material) are split into words (at non-letters and
// lower→upper case changes) and matched against keyword stems, garments before skin:
//   jacket/coat/outer/hoodie/parka → outer; shoe/boot/foot/feet/footwear/sneaker/sandal → shoes;
//   shirt/top/tshirt/torso/blouse/sweater/sleeve → upper;
//   pants/trouser/leg/bottom/skirt/short/jean → lower; hair/beard → hair;
//   skin/body/head/face/hand/arm/neck → skin.
#include <ATen/core/Tensor.h>

#include <filesystem>
#include <string>
#include <vector>

#include "dama/importer/subject_mesh.h"

namespace dama::importer {

struct PartDecision {
  std::string part;  // Part::name()
  int64_t triangles = 0;
  int label = 0;       // 0: ignored (--ignore)
  std::string reason;  // "rule 3 (material Skin*)", "name: 'shirt' in TShirt", "faces map", ...
};

struct Labelling {
  at::Tensor face_labels;               // (F) int64 label ids, faces as merge_parts orders them
  std::vector<PartDecision> decisions;  // one per part
  std::string table() const;            // the decisions, aligned, for the terminal
};

struct LabelOptions {
  std::filesystem::path map;        // parts.json, a .npy per-face array, or empty (heuristics)
  std::vector<std::string> ignore;  // glob patterns on Part::name(): parts left out
};

// Throws dama::Error naming the map file (bad JSON, unknown label, wrong face count) or, with
// heuristics / rules, listing every part that nothing matched.
Labelling label_parts(const SubjectMesh& subject, const LabelOptions& options);

// The words of a name, lower case: "LongSleeveShirt_01" → long, sleeve, shirt.
std::vector<std::string> name_words(const std::string& name);
// The heuristic label of one name (0 when nothing matches) and the keyword that decided it.
int heuristic_label(const std::string& name, std::string* keyword = nullptr);

}  // namespace dama::importer
