#include "dama/io/ply.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>

#include "dama/core/atomic_write.h"
#include "dama/core/error.h"

namespace fs = std::filesystem;

namespace dama::io {
namespace {

constexpr std::size_t kMaxHeaderBytes = 1 << 20;

struct TypeName {
  const char* name;
  PlyType type;
};
constexpr TypeName kTypeNames[] = {
    {"char", PlyType::kInt8},       {"int8", PlyType::kInt8},       {"uchar", PlyType::kUInt8},
    {"uint8", PlyType::kUInt8},     {"short", PlyType::kInt16},     {"int16", PlyType::kInt16},
    {"ushort", PlyType::kUInt16},   {"uint16", PlyType::kUInt16},   {"int", PlyType::kInt32},
    {"int32", PlyType::kInt32},     {"uint", PlyType::kUInt32},     {"uint32", PlyType::kUInt32},
    {"float", PlyType::kFloat32},   {"float32", PlyType::kFloat32}, {"double", PlyType::kFloat64},
    {"float64", PlyType::kFloat64},
};

int type_size(PlyType t) {
  switch (t) {
    case PlyType::kInt8:
    case PlyType::kUInt8:
      return 1;
    case PlyType::kInt16:
    case PlyType::kUInt16:
      return 2;
    case PlyType::kInt32:
    case PlyType::kUInt32:
    case PlyType::kFloat32:
      return 4;
    case PlyType::kFloat64:
      return 8;
  }
  return 0;
}

bool is_integer(PlyType t) {
  return t != PlyType::kFloat32 && t != PlyType::kFloat64;
}

PlyType parse_type(const std::string& word, const std::string& source, int line) {
  for (const auto& tn : kTypeNames) {
    if (word == tn.name) return tn.type;
  }
  throw Error(source,
              "header line " + std::to_string(line) + ": unknown property type '" + word + "'");
}

std::vector<std::string> split_words(const std::string& line) {
  std::istringstream in(line);
  std::vector<std::string> words;
  for (std::string w; in >> w;) words.push_back(w);
  return words;
}

// Binary values: little- or big-endian, bounds-checked.
class BinaryCursor {
 public:
  BinaryCursor(const char* begin, const char* end, bool swap) : p_(begin), end_(end), swap_(swap) {}
  bool has(std::size_t n) const { return static_cast<std::size_t>(end_ - p_) >= n; }
  std::size_t remaining() const { return static_cast<std::size_t>(end_ - p_); }

  // Caller ensures has(type_size(t)).
  double read(PlyType t) {
    unsigned char b[8];
    const int n = type_size(t);
    std::memcpy(b, p_, n);
    p_ += n;
    if (swap_) std::reverse(b, b + n);
    switch (t) {
      case PlyType::kInt8:
        return static_cast<std::int8_t>(b[0]);
      case PlyType::kUInt8:
        return b[0];
      case PlyType::kInt16:
        return as<std::int16_t>(b);
      case PlyType::kUInt16:
        return as<std::uint16_t>(b);
      case PlyType::kInt32:
        return as<std::int32_t>(b);
      case PlyType::kUInt32:
        return as<std::uint32_t>(b);
      case PlyType::kFloat32:
        return as<float>(b);
      case PlyType::kFloat64:
        return as<double>(b);
    }
    return 0;
  }

 private:
  template <typename T>
  static T as(const unsigned char* b) {
    T v;
    std::memcpy(&v, b, sizeof v);
    return v;
  }
  const char* p_;
  const char* end_;
  bool swap_;
};

// ASCII values: whitespace-separated tokens.
class AsciiCursor {
 public:
  AsciiCursor(const char* begin, const char* end) : begin_(begin), p_(begin), end_(end) {}
  // False at the end of the data.
  bool read(PlyType t, double* value) {
    while (p_ < end_ && std::isspace(static_cast<unsigned char>(*p_))) ++p_;
    if (p_ >= end_) return false;
    const char* tok_end = p_;
    while (tok_end < end_ && !std::isspace(static_cast<unsigned char>(*tok_end))) ++tok_end;
    const std::string token(p_, tok_end);
    char* parsed_end = nullptr;
    errno = 0;
    *value = is_integer(t) ? static_cast<double>(std::strtoll(token.c_str(), &parsed_end, 10))
                           : std::strtod(token.c_str(), &parsed_end);
    bad_token_ = parsed_end != token.c_str() + token.size() || errno == ERANGE;
    if (bad_token_) token_ = token;
    p_ = tok_end;
    return true;
  }
  bool bad_token() const { return bad_token_; }
  const std::string& token() const { return token_; }
  // Line number (1-based, counted from the start of the data) of the last token read.
  int line(int header_lines) const {
    return header_lines + 1 + static_cast<int>(std::count(begin_, p_, '\n'));
  }

 private:
  const char* begin_;
  const char* p_;
  const char* end_;
  bool bad_token_ = false;
  std::string token_;
};

struct ValueSource {
  PlyFormat format;
  BinaryCursor* binary;
  AsciiCursor* ascii;
  int header_lines;
  std::string source;
  const PlyElement* element = nullptr;
  std::int64_t row = 0;

  [[noreturn]] void truncated() const {
    throw Error(source, "truncated data: the file ends in element '" + element->name + "' at row " +
                            std::to_string(row) + " of " + std::to_string(element->count));
  }

  double next(PlyType t, const PlyProperty& prop) {
    if (format != PlyFormat::kAscii) {
      if (!binary->has(type_size(t))) truncated();
      return binary->read(t);
    }
    double v = 0;
    if (!ascii->read(t, &v)) truncated();
    if (ascii->bad_token()) {
      throw Error(source, "line " + std::to_string(ascii->line(header_lines)) + ": '" +
                              ascii->token() + "' is not a valid " + ply_type_name(t) +
                              " for property '" + prop.name + "' of element '" + element->name +
                              "'");
    }
    return v;
  }
};

// The data section in one read (no stream-buffer copies: splat files are large).
std::string read_data_section(const fs::path& path, std::size_t offset) {
  const std::string source = path.string();
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  require(in.good(), source, std::string("cannot open: ") + std::strerror(errno));
  const auto size = static_cast<std::size_t>(in.tellg());
  std::string data(size > offset ? size - offset : 0, '\0');
  in.seekg(static_cast<std::streamoff>(offset));
  in.read(data.data(), static_cast<std::streamsize>(data.size()));
  require(static_cast<std::size_t>(in.gcount()) == data.size(), source, "read failed");
  return data;
}

}  // namespace

const PlyProperty* PlyElement::find(const std::string& property) const {
  for (const auto& p : properties) {
    if (p.name == property) return &p;
  }
  return nullptr;
}

const PlyElement* PlyHeader::find(const std::string& name) const {
  for (const auto& e : elements) {
    if (e.name == name) return &e;
  }
  return nullptr;
}

const char* ply_type_name(PlyType type) {
  switch (type) {
    case PlyType::kInt8:
      return "char";
    case PlyType::kUInt8:
      return "uchar";
    case PlyType::kInt16:
      return "short";
    case PlyType::kUInt16:
      return "ushort";
    case PlyType::kInt32:
      return "int";
    case PlyType::kUInt32:
      return "uint";
    case PlyType::kFloat32:
      return "float";
    case PlyType::kFloat64:
      return "double";
  }
  return "?";
}

int ply_type_size(PlyType type) {
  return type_size(type);
}

const char* ply_format_name(PlyFormat format) {
  switch (format) {
    case PlyFormat::kAscii:
      return "ascii";
    case PlyFormat::kBinaryLittleEndian:
      return "binary_little_endian";
    case PlyFormat::kBinaryBigEndian:
      return "binary_big_endian";
  }
  return "?";
}

PlyHeader read_ply_header(const fs::path& path) {
  const std::string source = path.string();
  std::error_code ec;
  require(fs::exists(path, ec), source, "file not found");
  require(fs::is_regular_file(path, ec), source, "not a regular file");
  std::ifstream in(path, std::ios::binary);
  require(in.good(), source, std::string("cannot open: ") + std::strerror(errno));

  PlyHeader header;
  std::string line;
  int line_no = 0;
  bool have_format = false;
  auto bad = [&](const std::string& what) {
    throw Error(source, "header line " + std::to_string(line_no) + ": " + what);
  };
  while (true) {
    if (!std::getline(in, line)) {
      throw Error(source, line_no == 0 ? "empty file" : "header has no 'end_header' line");
    }
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (static_cast<std::size_t>(in.tellg()) > kMaxHeaderBytes) bad("header too long");
    if (line.find('\0') != std::string::npos) bad("contains a NUL byte");
    if (line_no == 1) {
      require(line == "ply", source, "not a PLY file (first line is not 'ply')");
      continue;
    }
    const std::vector<std::string> w = split_words(line);
    if (w.empty()) continue;
    if (w[0] == "end_header") break;
    if (w[0] == "comment" || w[0] == "obj_info") {
      header.comments.push_back(line.size() > w[0].size() + 1 ? line.substr(w[0].size() + 1) : "");
    } else if (w[0] == "format") {
      if (w.size() != 3) bad("malformed format line");
      if (w[1] == "ascii") {
        header.format = PlyFormat::kAscii;
      } else if (w[1] == "binary_little_endian") {
        header.format = PlyFormat::kBinaryLittleEndian;
      } else if (w[1] == "binary_big_endian") {
        header.format = PlyFormat::kBinaryBigEndian;
      } else {
        bad("unknown format '" + w[1] + "'");
      }
      have_format = true;
    } else if (w[0] == "element") {
      if (w.size() != 3) bad("malformed element line");
      char* end = nullptr;
      const long long count = std::strtoll(w[2].c_str(), &end, 10);
      if (*end != '\0' || count < 0) bad("bad element count '" + w[2] + "'");
      if (header.find(w[1])) bad("element '" + w[1] + "' declared twice");
      header.elements.push_back({w[1], count, {}});
    } else if (w[0] == "property") {
      if (header.elements.empty()) bad("property before any element");
      PlyProperty prop;
      if (w.size() == 5 && w[1] == "list") {
        prop.is_list = true;
        prop.count_type = parse_type(w[2], source, line_no);
        prop.type = parse_type(w[3], source, line_no);
        prop.name = w[4];
        if (!is_integer(prop.count_type)) bad("list count type must be an integer type");
      } else if (w.size() == 3) {
        prop.type = parse_type(w[1], source, line_no);
        prop.name = w[2];
      } else {
        bad("malformed property line");
      }
      PlyElement& element = header.elements.back();
      if (element.find(prop.name)) {
        bad("property '" + prop.name + "' of element '" + element.name + "' declared twice");
      }
      element.properties.push_back(prop);
    } else {
      bad("unknown keyword '" + w[0] + "'");
    }
  }
  require(have_format, source, "header has no 'format' line");
  header.data_offset = static_cast<std::size_t>(in.tellg());
  header.lines = line_no;
  return header;
}

PlyContent read_ply(const fs::path& path, const PlyRequest& request) {
  PlyContent content;
  content.header = read_ply_header(path);
  const PlyHeader& header = content.header;
  const std::string data = read_data_section(path, header.data_offset);
  const std::string source = path.string();
  const char* begin = data.data();
  const char* end = data.data() + data.size();
  BinaryCursor binary(begin, end, header.format == PlyFormat::kBinaryBigEndian);
  AsciiCursor ascii(begin, end);
  ValueSource values{header.format, &binary, &ascii, header.lines, source};

  for (const PlyElement& element : header.elements) {
    values.element = &element;
    values.row = 0;
    const auto wanted_it = request.find(element.name);
    const std::set<std::string>* wanted = wanted_it == request.end() ? nullptr : &wanted_it->second;
    // Binary rows take at least one byte per property: reject absurd counts before allocating.
    if (header.format != PlyFormat::kAscii && !element.properties.empty() &&
        static_cast<std::size_t>(element.count) > binary.remaining()) {
      values.truncated();
    }
    // Per property: where its values go (nullptr = dropped).
    std::vector<std::vector<float>*> scalar_out(element.properties.size(), nullptr);
    std::vector<PlyList*> list_out(element.properties.size(), nullptr);
    PlyElementData* data = nullptr;
    if (wanted) {
      data = &content.elements[element.name];
      data->count = element.count;
      for (std::size_t i = 0; i < element.properties.size(); ++i) {
        const PlyProperty& p = element.properties[i];
        if (!wanted->count(p.name)) continue;
        if (p.is_list) {
          list_out[i] = &data->lists[p.name];
          list_out[i]->offsets.reserve(element.count + 1);
          list_out[i]->offsets.push_back(0);
        } else {
          scalar_out[i] = &data->scalars[p.name];
          scalar_out[i]->reserve(element.count);
        }
      }
    }
    if (element.properties.empty()) continue;  // rows of nothing: no bytes to read, however many
    for (std::int64_t row = 0; row < element.count; ++row) {
      values.row = row;
      for (std::size_t i = 0; i < element.properties.size(); ++i) {
        const PlyProperty& p = element.properties[i];
        if (!p.is_list) {
          const double v = values.next(p.type, p);
          if (scalar_out[i]) scalar_out[i]->push_back(static_cast<float>(v));
          continue;
        }
        const double n = values.next(p.count_type, p);
        if (n < 0) {
          throw Error(source, "element '" + element.name + "' row " + std::to_string(row) +
                                  ": negative list length for '" + p.name + "'");
        }
        const auto count = static_cast<std::int64_t>(n);
        for (std::int64_t k = 0; k < count; ++k) {
          const double item = values.next(p.type, p);
          if (list_out[i]) list_out[i]->values.push_back(static_cast<std::int64_t>(item));
        }
        if (list_out[i]) list_out[i]->offsets.push_back(list_out[i]->values.size());
      }
    }
  }
  return content;
}

void PlyWriter::comment(const std::string& text) {
  comments_.push_back(text);
}

void PlyWriter::begin_element(const std::string& name, std::int64_t count) {
  elements_.push_back({name, count, {}});
}

void PlyWriter::add_property(const std::string& name, PlyType type) {
  elements_.back().properties.push_back({name, type, false, PlyType::kUInt8});
}

void PlyWriter::add_list_property(const std::string& name, PlyType count_type, PlyType item_type) {
  elements_.back().properties.push_back({name, item_type, true, count_type});
}

std::string PlyWriter::header() const {
  std::string h = "ply\nformat binary_little_endian 1.0\n";
  for (const auto& c : comments_) h += "comment " + c + "\n";
  for (const auto& e : elements_) {
    h += "element " + e.name + " " + std::to_string(e.count) + "\n";
    for (const auto& p : e.properties) {
      if (p.is_list) {
        h += std::string("property list ") + ply_type_name(p.count_type) + " " +
             ply_type_name(p.type) + " " + p.name + "\n";
      } else {
        h += std::string("property ") + ply_type_name(p.type) + " " + p.name + "\n";
      }
    }
  }
  return h + "end_header\n";
}

void PlyWriter::write(const fs::path& path) const {
  write_file_atomic(path, header() + body_);
}

}  // namespace dama::io
