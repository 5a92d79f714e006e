#pragma once
// The .npy byte format shared by the .npy and .npz code (internal to dama_io).
#include <ATen/core/Tensor.h>

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace dama::io::npy {

// Reads up to n bytes into dst; returns how many were read (0 at the end). Throws on I/O errors.
using ReadFn = std::function<std::size_t(void* dst, std::size_t n)>;

struct Header {
  std::string descr;  // as stored, e.g. "<f4"
  bool fortran_order = false;
  std::vector<std::int64_t> shape;
  char byte_order = '|';  // '<', '>', '|' (not applicable) after resolving '='
  char kind = 0;          // numpy kind: 'f', 'i', 'u', 'b', 'U', 'S', 'O', ...
  int item_size = 0;      // bytes per element (for 'U': 4 per character)
  bool structured = false;

  std::int64_t numel() const;
};

// Reads the magic, version and header dict. `what` prefixes errors ("array 'betas'").
// total_bytes: the size of the whole .npy (file or archive member) when known; a header whose
// shape needs more data than follows it is refused here, before anything is allocated.
constexpr std::uint64_t kUnknownSize = ~std::uint64_t{0};
Header read_header(const ReadFn& read, const std::string& source, const std::string& what,
                   std::uint64_t total_bytes = kUnknownSize);

// The value an .npy body decodes to: a tensor, or a string for string dtypes.
struct Value {
  at::Tensor tensor;
  std::string text;
  bool is_string = false;
};
// Reads the data described by `header`; rejects object, structured and unknown dtypes.
Value read_body(const Header& header, const ReadFn& read, const std::string& source,
                const std::string& what);

// The complete .npy file content for a tensor (CPU, any supported dtype, any strides).
std::string encode_tensor(const at::Tensor& array, const std::string& source);
// A 0-d '<U..' array holding `text` (UTF-8 in, UTF-32 on disk).
std::string encode_string(const std::string& text, const std::string& source);

std::string shape_string(const std::vector<std::int64_t>& shape);

}  // namespace dama::io::npy
