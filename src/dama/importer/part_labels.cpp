#include "dama/importer/part_labels.h"

#include <ATen/ATen.h>
#include <fnmatch.h>

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <sstream>
#include <utility>

#include "dama/core/error.h"
#include "dama/core/json.h"
#include "dama/core/labels.h"
#include "dama/io/npz.h"

namespace fs = std::filesystem;

namespace dama::importer {
namespace {

struct Keyword {
  const char* word;
  bool prefix;  // matches words that start with it ("shirt" → "shirts"), else the whole word
};
struct Category {
  int label;
  std::vector<Keyword> keywords;
};

// Garments before skin, so that "BodyShirt" is a shirt.
const std::vector<Category>& categories() {
  static const std::vector<Category> c = {
      {kOuter,
       {{"jacket", true}, {"coat", false}, {"outer", true}, {"hoodie", true}, {"parka", true}}},
      {kShoes,
       {{"shoe", true},
        {"boot", true},
        {"foot", false},
        {"feet", false},
        {"footwear", true},
        {"sneaker", true},
        {"sandal", true}}},
      {kUpper,
       {{"shirt", true},
        {"top", false},
        {"tops", false},
        {"tshirt", true},
        {"torso", true},
        {"blouse", true},
        {"sweater", true},
        {"sleeve", true}}},
      {kLower,
       {{"pant", true},
        {"trouser", true},
        {"leg", false},
        {"legs", false},
        {"bottom", true},
        {"skirt", true},
        {"short", false},
        {"shorts", false},
        {"jean", true}}},
      {kHair, {{"hair", true}, {"beard", true}}},
      {kSkin,
       {{"skin", true},
        {"body", false},
        {"head", false},
        {"face", false},
        {"hand", false},
        {"hands", false},
        {"arm", false},
        {"arms", false},
        {"neck", false}}},
  };
  return c;
}

bool glob_matches(const std::string& pattern, const std::string& name) {
  return fnmatch(pattern.c_str(), name.c_str(), FNM_CASEFOLD) == 0;
}

struct Rule {
  std::string node, mesh, material;  // empty: not constrained
  int label = 0;
  std::string text;  // "node *Torso*, material Skin*"
  bool matches(const Part& p) const {
    return (node.empty() || glob_matches(node, p.node)) &&
           (mesh.empty() || glob_matches(mesh, p.mesh)) &&
           (material.empty() || glob_matches(material, p.material));
  }
};

std::vector<Rule> read_rules(const fs::path& path) {
  const std::string source = path.string();
  const Json j = read_json(path);
  require(j.is_array() && !j.empty(), source, "expected a non-empty list of rules");
  std::vector<Rule> rules;
  for (std::size_t i = 0; i < j.size(); ++i) {
    const std::string where = source + ": rule " + std::to_string(i + 1);
    const Json& r = j[i];
    require(r.is_object(), where, "expected an object");
    Rule rule;
    for (const auto& [key, value] : r.items()) {
      require(key == "node" || key == "mesh" || key == "material" || key == "label", where,
              "unknown key '" + key + "' (keys: node, mesh, material, label)");
      require(value.is_string() && !value.get<std::string>().empty(), where,
              "'" + key + "' must be a non-empty string");
    }
    require(r.contains("label"), where, "has no 'label'");
    rule.label = label_from_name(r.at("label").get<std::string>(), where);
    require(rule.label != kBackground, where, "'background' is not a layer");
    const std::pair<const char*, std::string*> fields[] = {
        {"node", &rule.node}, {"mesh", &rule.mesh}, {"material", &rule.material}};
    for (const auto& [key, pattern] : fields) {
      if (!r.contains(key)) continue;
      *pattern = r.at(key).get<std::string>();
      rule.text += std::string(rule.text.empty() ? "" : ", ") + key + " " + *pattern;
    }
    require(!rule.text.empty(), where, "needs at least one of node, mesh, material");
    rules.push_back(rule);
  }
  return rules;
}

bool ignored(const Part& p, const std::vector<std::string>& patterns) {
  return std::any_of(patterns.begin(), patterns.end(), [&](const std::string& g) {
    return glob_matches(g, p.name()) || glob_matches(g, p.node) || glob_matches(g, p.mesh) ||
           glob_matches(g, p.material);
  });
}

std::string unmatched_message(const std::vector<std::string>& unmatched, bool heuristics) {
  std::string list;
  for (const auto& u : unmatched) list += (list.empty() ? "" : "; ") + u;
  return std::to_string(unmatched.size()) +
         (heuristics ? " part(s) have no name that says what they are: "
                     : " part(s) match no rule: ") +
         list +
         (heuristics ? " (give --parts parts.json, or --ignore PATTERN)"
                     : " (add a rule, or --ignore PATTERN)");
}

}  // namespace

std::vector<std::string> name_words(const std::string& name) {
  std::vector<std::string> words;
  std::string cur;
  auto flush = [&] {
    if (!cur.empty()) words.push_back(cur);
    cur.clear();
  };
  for (std::size_t i = 0; i < name.size(); ++i) {
    const unsigned char c = static_cast<unsigned char>(name[i]);
    if (!std::isalpha(c)) {
      flush();
      continue;
    }
    // A new word at lower→upper ("LongSleeve") and at upper→upper+lower ("TShirt" → T, Shirt).
    const bool upper = std::isupper(c);
    if (upper && !cur.empty()) {
      const unsigned char prev = static_cast<unsigned char>(name[i - 1]);
      const bool next_lower =
          i + 1 < name.size() && std::islower(static_cast<unsigned char>(name[i + 1]));
      if (std::islower(prev) || (std::isupper(prev) && next_lower)) flush();
    }
    cur.push_back(static_cast<char>(std::tolower(c)));
  }
  flush();
  return words;
}

int heuristic_label(const std::string& name, std::string* keyword) {
  const std::vector<std::string> words = name_words(name);
  for (const Category& c : categories()) {
    for (const Keyword& k : c.keywords) {
      for (const std::string& w : words) {
        const bool hit = k.prefix ? w.rfind(k.word, 0) == 0 : w == k.word;
        if (!hit) continue;
        if (keyword) *keyword = k.word;
        return c.label;
      }
    }
  }
  return 0;
}

std::string Labelling::table() const {
  std::size_t width = 4;
  for (const auto& d : decisions) width = std::max(width, d.part.size());
  std::ostringstream out;
  char line[64];
  out << "part" << std::string(width - 4, ' ') << "  triangles  label   why\n";
  for (const auto& d : decisions) {
    std::snprintf(line, sizeof line, "  %9lld  %-6s  ", static_cast<long long>(d.triangles),
                  d.label == 0 ? "-" : label_name(d.label).c_str());
    out << d.part << std::string(width - d.part.size(), ' ') << line << d.reason << "\n";
  }
  return out.str();
}

Labelling label_parts(const SubjectMesh& subject, const LabelOptions& o) {
  Labelling out;
  std::vector<at::Tensor> labels;
  const std::string ext = o.map.extension().string();
  if (!o.map.empty() && (ext == ".npy" || ext == ".NPY")) {
    const std::string source = o.map.string();
    const at::Tensor raw = io::read_npy(o.map);
    require(raw.dim() == 1, source, "expected a one-dimensional array of face labels");
    require(!at::isFloatingType(raw.scalar_type()) && raw.scalar_type() != at::kBool, source,
            "face labels must be integers");
    require(raw.size(0) == subject.num_faces(), source,
            "has " + std::to_string(raw.size(0)) + " labels for " +
                std::to_string(subject.num_faces()) + " faces");
    const at::Tensor all = raw.to(at::kLong);
    const at::Tensor bad = ((all < 1) | (all >= kNumLabels)).nonzero();
    require(bad.size(0) == 0, source,
            bad.size(0) == 0 ? ""
                             : "face " + std::to_string(bad[0][0].item<int64_t>()) + " has label " +
                                   std::to_string(all[bad[0][0]].item<int64_t>()) +
                                   " (expected 1..6: skin, hair, shoes, upper, lower, outer)");
    int64_t start = 0;
    for (const Part& p : subject.parts) {
      const at::Tensor part = all.narrow(0, start, p.faces.size(0));
      start += p.faces.size(0);
      labels.push_back(part);
      const int majority = static_cast<int>(at::bincount(part).argmax().item<int64_t>());
      const int64_t kinds = (at::bincount(part) > 0).sum().item<int64_t>();
      out.decisions.push_back({p.name(), p.faces.size(0), majority,
                               "per-face map (" + std::to_string(kinds) + " labels)"});
    }
    out.face_labels = at::cat(labels).contiguous();
    return out;
  }

  const std::vector<Rule> rules = o.map.empty() ? std::vector<Rule>{} : read_rules(o.map);
  std::vector<std::string> unmatched;
  for (const Part& p : subject.parts) {
    PartDecision d{p.name(), p.faces.size(0), 0, ""};
    if (ignored(p, o.ignore)) {
      d.reason = "ignored (--ignore)";
    } else if (!rules.empty()) {
      for (std::size_t r = 0; r < rules.size() && d.label == 0; ++r) {
        if (!rules[r].matches(p)) continue;
        d.label = rules[r].label;
        d.reason = "rule " + std::to_string(r + 1) + " (" + rules[r].text + ")";
      }
    } else {
      for (const std::string* name : {&p.material, &p.mesh, &p.node}) {
        std::string keyword;
        if (const int l = heuristic_label(*name, &keyword); l != 0) {
          d.label = l;
          d.reason = "name: '" + keyword + "' in " + *name;
          break;
        }
      }
    }
    if (d.label == 0 && d.reason.empty()) unmatched.push_back(p.name());
    labels.push_back(at::full({p.faces.size(0)}, static_cast<int64_t>(d.label), at::kLong));
    out.decisions.push_back(std::move(d));
  }
  if (!unmatched.empty()) {
    throw Error(o.map.empty() ? subject.source.string() : o.map.string(),
                unmatched_message(unmatched, o.map.empty()));
  }
  out.face_labels = at::cat(labels).contiguous();
  require((out.face_labels > 0).any().item<bool>(), subject.source.string(),
          "every part is ignored: nothing left to import");
  return out;
}

}  // namespace dama::importer
