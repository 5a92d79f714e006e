#include "dama/io/npy_format.h"

#include <ATen/ATen.h>

#include <algorithm>
#include <cctype>
#include <cstring>
#include <limits>
#include <string_view>

#include "dama/core/error.h"

namespace dama::io::npy {
namespace {

constexpr char kMagic[] = "\x93NUMPY";
constexpr std::size_t kMagicLen = 6;
constexpr std::size_t kAlign = 64;

std::string prefix(const std::string& what) {
  return what.empty() ? "" : what + ": ";
}

void read_exact(const ReadFn& read, void* dst, std::size_t n, const std::string& source,
                const std::string& what, const char* part) {
  auto* out = static_cast<char*>(dst);
  std::size_t done = 0;
  while (done < n) {
    const std::size_t got = read(out + done, n - done);
    if (got == 0) {
      throw Error(source, prefix(what) + "truncated " + part + ": expected " + std::to_string(n) +
                              " bytes, found " + std::to_string(done));
    }
    done += got;
  }
}

// A recursive-descent parser for the Python dict literal of an .npy header.
class HeaderParser {
 public:
  HeaderParser(std::string_view text, std::string source, std::string what)
      : text_(text), source_(std::move(source)), what_(std::move(what)) {}

  Header parse() {
    Header h;
    bool have_descr = false, have_order = false, have_shape = false;
    expect('{');
    while (!consume('}')) {
      const std::string key = parse_string();
      expect(':');
      if (key == "descr") {
        skip_ws();
        if (peek() == '[') {
          h.structured = true;
          h.descr = skip_balanced();
        } else {
          h.descr = parse_string();
        }
        have_descr = true;
      } else if (key == "fortran_order") {
        h.fortran_order = parse_bool();
        have_order = true;
      } else if (key == "shape") {
        h.shape = parse_shape();
        have_shape = true;
      } else {
        skip_balanced();
      }
      if (!consume(',')) {
        expect('}');
        break;
      }
    }
    if (!have_descr || !have_order || !have_shape) {
      fail("header lacks one of 'descr', 'fortran_order', 'shape'");
    }
    return h;
  }

 private:
  [[noreturn]] void fail(const std::string& msg) const {
    throw Error(source_, prefix(what_) + "bad npy header (" + msg + "): " + std::string(text_));
  }
  void skip_ws() {
    while (pos_ < text_.size() && std::isspace(static_cast<unsigned char>(text_[pos_]))) ++pos_;
  }
  char peek() const { return pos_ < text_.size() ? text_[pos_] : '\0'; }
  bool consume(char c) {
    skip_ws();
    if (peek() != c) return false;
    ++pos_;
    return true;
  }
  void expect(char c) {
    if (!consume(c)) fail(std::string("expected '") + c + "'");
  }
  std::string parse_string() {
    skip_ws();
    const char quote = peek();
    if (quote != '\'' && quote != '"') fail("expected a string");
    const std::size_t end = text_.find(quote, pos_ + 1);
    if (end == std::string_view::npos) fail("unterminated string");
    std::string s(text_.substr(pos_ + 1, end - pos_ - 1));
    pos_ = end + 1;
    return s;
  }
  bool parse_bool() {
    skip_ws();
    if (text_.compare(pos_, 4, "True") == 0) {
      pos_ += 4;
      return true;
    }
    if (text_.compare(pos_, 5, "False") == 0) {
      pos_ += 5;
      return false;
    }
    fail("expected True or False");
  }
  std::int64_t parse_int() {
    skip_ws();
    std::size_t start = pos_;
    while (pos_ < text_.size() && std::isdigit(static_cast<unsigned char>(text_[pos_]))) ++pos_;
    if (pos_ == start || pos_ - start > 18) fail("expected a dimension");
    const std::int64_t v = std::stoll(std::string(text_.substr(start, pos_ - start)));
    if (peek() == 'L') ++pos_;  // Python 2 long literal
    return v;
  }
  std::vector<std::int64_t> parse_shape() {
    std::vector<std::int64_t> shape;
    expect('(');
    while (!consume(')')) {
      shape.push_back(parse_int());
      if (!consume(',')) {
        expect(')');
        break;
      }
    }
    return shape;
  }
  // Skips one value (nested brackets and strings included); returns its text.
  std::string skip_balanced() {
    skip_ws();
    const std::size_t start = pos_;
    int depth = 0;
    while (pos_ < text_.size()) {
      const char c = text_[pos_];
      if (c == '\'' || c == '"') {
        parse_string();
        continue;
      }
      if (c == '[' || c == '(' || c == '{') ++depth;
      if (c == ']' || c == ')' || c == '}') {
        if (depth == 0) break;
        --depth;
      }
      if (c == ',' && depth == 0) break;
      ++pos_;
    }
    return std::string(text_.substr(start, pos_ - start));
  }

  std::string_view text_;
  std::size_t pos_ = 0;
  std::string source_;
  std::string what_;
};

// Splits "<f4" into byte order, kind and item size.
void parse_descr(Header& h, const std::string& source, const std::string& what) {
  if (h.structured) return;
  const std::string& d = h.descr;
  std::size_t i = 0;
  char order = '|';
  if (!d.empty() && std::strchr("<>|=", d[0])) order = d[i++];
  if (order == '=') order = '<';  // every supported platform is little-endian
  if (i >= d.size()) throw Error(source, prefix(what) + "bad dtype '" + d + "'");
  h.byte_order = order;
  h.kind = d[i++];
  std::size_t j = i;
  while (j < d.size() && std::isdigit(static_cast<unsigned char>(d[j]))) ++j;
  if (j - i > 6) throw Error(source, prefix(what) + "bad dtype '" + d + "' (item size too large)");
  const int count = j > i ? std::stoi(d.substr(i, j - i)) : 0;
  h.item_size = h.kind == 'U' ? 4 * count : count;
}

at::ScalarType storage_type(char kind, int size) {
  switch (kind) {
    case 'f':
      if (size == 2) return at::kHalf;
      if (size == 4) return at::kFloat;
      if (size == 8) return at::kDouble;
      break;
    case 'i':
      if (size == 1) return at::kChar;
      if (size == 2) return at::kShort;
      if (size == 4) return at::kInt;
      if (size == 8) return at::kLong;
      break;
    case 'u':
      if (size == 1) return at::kByte;
      if (size == 2) return at::kShort;  // raw bits; widened after reading
      if (size == 4) return at::kInt;
      if (size == 8) return at::kLong;
      break;
    case 'b':
      if (size == 1) return at::kByte;  // normalised to bool after reading
      break;
    default:
      break;
  }
  return at::ScalarType::Undefined;
}

void swap_bytes(void* data, std::int64_t count, int size) {
  auto* p = static_cast<unsigned char*>(data);
  for (std::int64_t e = 0; e < count; ++e, p += size) std::reverse(p, p + size);
}

void append_utf8(std::string& out, std::uint32_t cp) {
  if (cp < 0x80) {
    out += static_cast<char>(cp);
  } else if (cp < 0x800) {
    out += static_cast<char>(0xC0 | (cp >> 6));
    out += static_cast<char>(0x80 | (cp & 0x3F));
  } else if (cp < 0x10000) {
    out += static_cast<char>(0xE0 | (cp >> 12));
    out += static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
    out += static_cast<char>(0x80 | (cp & 0x3F));
  } else {
    out += static_cast<char>(0xF0 | (cp >> 18));
    out += static_cast<char>(0x80 | ((cp >> 12) & 0x3F));
    out += static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
    out += static_cast<char>(0x80 | (cp & 0x3F));
  }
}

std::vector<std::uint32_t> decode_utf8(const std::string& text, const std::string& source) {
  std::vector<std::uint32_t> cps;
  for (std::size_t i = 0; i < text.size();) {
    const auto c = static_cast<unsigned char>(text[i]);
    const int extra = c < 0x80           ? 0
                      : (c >> 5) == 0x6  ? 1
                      : (c >> 4) == 0xE  ? 2
                      : (c >> 3) == 0x1E ? 3
                                         : -1;
    if (extra < 0 || i + extra >= text.size()) throw Error(source, "string is not valid UTF-8");
    std::uint32_t cp = extra == 0 ? c : c & (0x3F >> extra);
    for (int k = 1; k <= extra; ++k) {
      const auto cc = static_cast<unsigned char>(text[i + k]);
      if ((cc & 0xC0) != 0x80) throw Error(source, "string is not valid UTF-8");
      cp = (cp << 6) | (cc & 0x3F);
    }
    cps.push_back(cp);
    i += extra + 1;
  }
  return cps;
}

std::string decode_string(const Header& h, const std::string& raw) {
  std::string out;
  if (h.kind == 'S') {
    out = raw;
  } else {
    for (std::size_t i = 0; i + 4 <= raw.size(); i += 4) {
      unsigned char b[4];
      std::memcpy(b, raw.data() + i, 4);
      if (h.byte_order == '>') std::reverse(b, b + 4);
      append_utf8(out, std::uint32_t(b[0]) | std::uint32_t(b[1]) << 8 | std::uint32_t(b[2]) << 16 |
                           std::uint32_t(b[3]) << 24);
    }
  }
  // numpy pads strings with NULs to the item size; trailing NULs are not part of the value.
  while (!out.empty() && out.back() == '\0') out.pop_back();
  return out;
}

std::string descr_of(at::ScalarType type, const std::string& source) {
  switch (type) {
    case at::kHalf:
      return "<f2";
    case at::kFloat:
      return "<f4";
    case at::kDouble:
      return "<f8";
    case at::kChar:
      return "|i1";
    case at::kShort:
      return "<i2";
    case at::kInt:
      return "<i4";
    case at::kLong:
      return "<i8";
    case at::kByte:
      return "|u1";
    case at::kBool:
      return "|b1";
    default:
      throw Error(source, std::string("cannot write dtype ") + at::toString(type) + " to npy");
  }
}

std::string prelude(const std::string& descr, const std::vector<std::int64_t>& shape) {
  std::string dict =
      "{'descr': '" + descr + "', 'fortran_order': False, 'shape': " + shape_string(shape) + ", }";
  std::size_t total = kMagicLen + 2 + 2 + dict.size() + 1;
  const bool v2 = dict.size() + kAlign + 1 > 65535;
  if (v2) total += 2;
  dict.append((kAlign - total % kAlign) % kAlign, ' ');
  dict += '\n';
  std::string out(kMagic, kMagicLen);
  out += static_cast<char>(v2 ? 2 : 1);
  out += '\0';
  const std::size_t len = dict.size();
  out += static_cast<char>(len & 0xFF);
  out += static_cast<char>((len >> 8) & 0xFF);
  if (v2) {
    out += static_cast<char>((len >> 16) & 0xFF);
    out += static_cast<char>((len >> 24) & 0xFF);
  }
  return out + dict;
}

}  // namespace

std::int64_t Header::numel() const {
  std::int64_t n = 1;
  for (std::int64_t d : shape) n *= d;
  return n;
}

std::string shape_string(const std::vector<std::int64_t>& shape) {
  std::string s = "(";
  for (std::size_t i = 0; i < shape.size(); ++i) {
    if (i) s += ", ";
    s += std::to_string(shape[i]);
  }
  if (shape.size() == 1) s += ",";
  return s + ")";
}

Header read_header(const ReadFn& read, const std::string& source, const std::string& what,
                   std::uint64_t total_bytes) {
  unsigned char start[kMagicLen + 2];
  read_exact(read, start, sizeof start, source, what, "npy header");
  if (std::memcmp(start, kMagic, kMagicLen) != 0) {
    throw Error(source, prefix(what) + "not an npy array (bad magic bytes)");
  }
  const int major = start[kMagicLen];
  std::uint32_t len = 0;
  if (major == 1) {
    unsigned char b[2];
    read_exact(read, b, 2, source, what, "npy header");
    len = b[0] | (b[1] << 8);
  } else if (major == 2 || major == 3) {
    unsigned char b[4];
    read_exact(read, b, 4, source, what, "npy header");
    len = b[0] | (b[1] << 8) | (b[2] << 16) | (std::uint32_t(b[3]) << 24);
  } else {
    throw Error(source, prefix(what) + "unsupported npy format version " + std::to_string(major));
  }
  if (len > (1u << 26)) throw Error(source, prefix(what) + "implausible npy header length");
  const std::uint64_t header_bytes = sizeof start + (major == 1 ? 2 : 4) + len;
  if (total_bytes != kUnknownSize && header_bytes > total_bytes) {
    throw Error(source, prefix(what) + "truncated npy header: its length field says " +
                            std::to_string(len) + " bytes, the file holds " +
                            std::to_string(total_bytes) + " in all");
  }
  std::string text(len, '\0');
  read_exact(read, text.data(), len, source, what, "npy header");
  Header h = HeaderParser(text, source, what).parse();
  // Even an empty array's other dimensions must multiply without overflow: its strides do.
  std::int64_t extent = 1;
  for (std::int64_t d : h.shape) {
    if (d < 0) throw Error(source, prefix(what) + "negative dimension in shape");
    if (d > 0 && extent > std::numeric_limits<std::int64_t>::max() / 8 / d) {
      throw Error(source, prefix(what) + "shape " + shape_string(h.shape) + " is too large");
    }
    extent *= std::max<std::int64_t>(d, 1);
  }
  parse_descr(h, source, what);
  if (total_bytes != kUnknownSize && h.kind != 'O') {
    const std::uint64_t available = total_bytes > header_bytes ? total_bytes - header_bytes : 0;
    // Dimension by dimension, so that a huge shape cannot overflow the product.
    const bool empty = std::find(h.shape.begin(), h.shape.end(), 0) != h.shape.end();
    std::uint64_t needed = empty ? 0 : static_cast<std::uint64_t>(std::max(h.item_size, 0));
    bool fits = true;
    for (std::int64_t d : h.shape) {
      if (empty || !fits) break;
      fits = needed <= available / static_cast<std::uint64_t>(d);
      needed *= static_cast<std::uint64_t>(d);
    }
    if (!fits || needed > available) {
      throw Error(source, prefix(what) + "the header declares shape " + shape_string(h.shape) +
                              " of dtype '" + h.descr + "', more data than the " +
                              std::to_string(available) +
                              " bytes that follow it (truncated file or corrupt header)");
    }
  }
  return h;
}

Value read_body(const Header& h, const ReadFn& read, const std::string& source,
                const std::string& what) {
  const std::string dtype = "dtype '" + h.descr + "'";
  if (h.kind == 'O') {
    throw Error(source, prefix(what) + "object array (" + dtype +
                            ", pickled Python objects) cannot be read");
  }
  if (h.structured) throw Error(source, prefix(what) + "structured " + dtype + " is not supported");

  std::int64_t numel = 1;
  for (std::int64_t d : h.shape) {
    if (d != 0 && numel > std::numeric_limits<std::int64_t>::max() / 8 / d) {
      throw Error(source, prefix(what) + "array too large");
    }
    numel *= d;
  }

  Value value;
  if (h.kind == 'U' || h.kind == 'S') {
    if (numel != 1) {
      throw Error(source, prefix(what) + "string array with " + std::to_string(numel) +
                              " elements is not supported (only single strings)");
    }
    std::string raw(h.item_size, '\0');
    read_exact(read, raw.data(), raw.size(), source, what, "data");
    value.is_string = true;
    value.text = decode_string(h, raw);
    return value;
  }

  const at::ScalarType stored = storage_type(h.kind, h.item_size);
  if (stored == at::ScalarType::Undefined) {
    throw Error(source, prefix(what) + "unsupported " + dtype);
  }
  // Fortran order: the bytes are the C-order layout of the reversed shape.
  std::vector<std::int64_t> physical = h.shape;
  if (h.fortran_order) std::reverse(physical.begin(), physical.end());
  at::Tensor t = at::empty(physical, at::TensorOptions().dtype(stored));
  read_exact(read, t.data_ptr(), static_cast<std::size_t>(numel) * h.item_size, source, what,
             "data");
  if (h.byte_order == '>' && h.item_size > 1) swap_bytes(t.data_ptr(), numel, h.item_size);
  if (h.fortran_order && physical.size() > 1) {
    std::vector<std::int64_t> order(physical.size());
    for (std::size_t i = 0; i < order.size(); ++i) order[i] = order.size() - 1 - i;
    t = t.permute(order).contiguous();
  }
  if (h.kind == 'b') {
    t = t.ne(0);
  } else if (h.kind == 'u' && h.item_size == 2) {
    t = t.to(at::kInt).bitwise_and(0xFFFF);
  } else if (h.kind == 'u' && h.item_size == 4) {
    t = t.to(at::kLong).bitwise_and(static_cast<int64_t>(0xFFFFFFFFLL));
  } else if (h.kind == 'u' && h.item_size == 8 && numel > 0) {
    if (t.lt(0).any().item<bool>()) {
      throw Error(source, prefix(what) + "uint64 value above the int64 range");
    }
  }
  value.tensor = t;
  return value;
}

std::string encode_tensor(const at::Tensor& array, const std::string& source) {
  require(array.defined(), source, "cannot write an undefined tensor");
  const at::Tensor t = array.cpu().contiguous();
  const std::string descr = descr_of(t.scalar_type(), source);
  std::vector<std::int64_t> shape(t.sizes().begin(), t.sizes().end());
  std::string out = prelude(descr, shape);
  const std::size_t bytes = static_cast<std::size_t>(t.numel()) * t.element_size();
  out.append(static_cast<const char*>(t.data_ptr()), bytes);
  return out;
}

std::string encode_string(const std::string& text, const std::string& source) {
  const std::vector<std::uint32_t> cps = decode_utf8(text, source);
  const std::size_t chars = std::max<std::size_t>(cps.size(), 1);
  std::string out = prelude("<U" + std::to_string(chars), {});
  for (std::size_t i = 0; i < chars; ++i) {
    const std::uint32_t cp = i < cps.size() ? cps[i] : 0;
    for (int b = 0; b < 4; ++b) out += static_cast<char>((cp >> (8 * b)) & 0xFF);
  }
  return out;
}

}  // namespace dama::io::npy
