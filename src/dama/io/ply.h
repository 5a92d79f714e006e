#pragma once
// Generic PLY access shared by the mesh and splat readers and by `dama info`: the header, and
// the values of selected properties. Formats: ascii, binary_little_endian, binary_big_endian.
// Properties that are not requested are parsed past (lists included) and dropped.
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <map>
#include <set>
#include <string>
#include <vector>

namespace dama::io {

enum class PlyFormat { kAscii, kBinaryLittleEndian, kBinaryBigEndian };
enum class PlyType { kInt8, kUInt8, kInt16, kUInt16, kInt32, kUInt32, kFloat32, kFloat64 };

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::kFloat32;  // the value type (for a list: of its items)
  bool is_list = false;
  PlyType count_type = PlyType::kUInt8;  // lists only
};

struct PlyElement {
  std::string name;
  std::int64_t count = 0;
  std::vector<PlyProperty> properties;
  const PlyProperty* find(const std::string& property) const;  // nullptr when absent
};

struct PlyHeader {
  PlyFormat format = PlyFormat::kBinaryLittleEndian;
  std::vector<std::string> comments;
  std::vector<PlyElement> elements;
  std::size_t data_offset = 0;                            // first byte after "end_header\n"
  int lines = 0;                                          // header lines, "ply" to "end_header"
  const PlyElement* find(const std::string& name) const;  // nullptr when absent
};

// Parses the header only; throws dama::Error naming the file for anything malformed.
PlyHeader read_ply_header(const std::filesystem::path& path);

const char* ply_type_name(PlyType type);  // "float", "uchar", ...
int ply_type_size(PlyType type);          // bytes in binary files
const char* ply_format_name(PlyFormat format);

// Values of one list property: items of row r are values[offsets[r] .. offsets[r+1]).
struct PlyList {
  std::vector<std::int64_t> offsets;  // rows + 1
  std::vector<std::int64_t> values;
};

// The requested properties of one element, one entry per requested property present.
struct PlyElementData {
  std::int64_t count = 0;
  std::map<std::string, std::vector<float>> scalars;  // scalar properties as float
  std::map<std::string, PlyList> lists;               // list properties (integer items)
};

// element name → property names wanted. Requested names that the file lacks are simply
// absent from the result; callers decide which are required.
using PlyRequest = std::map<std::string, std::set<std::string>>;

struct PlyContent {
  PlyHeader header;
  std::map<std::string, PlyElementData> elements;  // only the requested elements present
};

PlyContent read_ply(const std::filesystem::path& path, const PlyRequest& request);

// Builds a binary little-endian PLY with one element of float columns and (optionally) one
// list element; used by the mesh and splat writers.
class PlyWriter {
 public:
  void comment(const std::string& text);
  // Starts element `name` with `count` rows; properties are added in file order.
  void begin_element(const std::string& name, std::int64_t count);
  void add_property(const std::string& name, PlyType type);
  void add_list_property(const std::string& name, PlyType count_type, PlyType item_type);
  // Raw little-endian row data for the element last begun, appended in order.
  std::string& body() { return body_; }
  std::string header() const;
  void write(const std::filesystem::path& path) const;  // atomic

 private:
  std::vector<std::string> comments_;
  std::vector<PlyElement> elements_;
  std::string body_;
};

// Appends v's bytes (the host is little-endian) to a PlyWriter body.
template <typename T>
void append_binary(std::string& out, T v) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &v, sizeof(T));
  out.append(bytes, sizeof(T));
}

}  // namespace dama::io
