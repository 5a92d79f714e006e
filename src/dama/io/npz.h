#pragma once
// NumPy .npy arrays and .npz archives (REFERENCE.md §F).
//
// Reading accepts npy format versions 1–3, little- and big-endian data (converted to native),
// C and Fortran order (returned C-contiguous), and zip members that are stored or deflated,
// with or without Zip64 extra fields (as current numpy writes them). Supported dtypes and
// the tensor dtype they become:
//   f2→kHalf f4→kFloat f8→kDouble  i1→kChar i2→kShort i4→kInt i8→kLong  b1→kBool
//   u1→kByte u2→kInt u4→kLong u8→kLong (unsigned types without a torch twin are widened;
//   a u8 value above INT64_MAX is an error)
// Single-element unicode ('<U..') and byte ('|S..') string arrays become strings. Object
// arrays ('|O', pickled) are an error, or skipped with NpzReadOptions::skip_object_arrays.
// Every error is a dama::Error naming the file (and the array's key in an archive).
//
// Writing produces npy version 1.0 headers padded to 64 bytes (version 2.0 only when a header
// exceeds 65535 bytes) and zip archives with stored or deflated members, always atomically.
#include <ATen/core/Tensor.h>

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

namespace dama::io {

struct Npz {
  std::map<std::string, at::Tensor> arrays;  // numeric/bool arrays, C-contiguous, CPU
  std::map<std::string, std::string>
      strings;                       // scalar unicode/bytes strings (UTF-8), e.g. "gender"
  std::vector<std::string> skipped;  // keys of object arrays skipped on request
  std::string source;                // the file it was read from (for error messages)

  bool has(const std::string& key) const;  // in arrays
  // Throws dama::Error(source, "missing array 'key'") when absent.
  const at::Tensor& get(const std::string& key) const;
};

struct NpzReadOptions {
  bool skip_object_arrays = false;  // default: an object array is a dama::Error
};

Npz read_npz(const std::filesystem::path& path, const NpzReadOptions& opts = {});
// Writes every array (dtypes: float16/32/64, int8/16/32/64, uint8, bool) and every string
// (as a 0-d '<U..' array) as `<key>.npy`; compress = deflate members. Atomic.
void write_npz(const std::filesystem::path& path, const Npz& npz, bool compress = false);

// A single .npy file. String arrays are an error here (use read_npz).
at::Tensor read_npy(const std::filesystem::path& path);
void write_npy(const std::filesystem::path& path, const at::Tensor& array);  // atomic

// What an array's header says, without reading its data.
struct NpyInfo {
  std::string key;    // member name without ".npy" (empty for a plain .npy file)
  std::string descr;  // numpy dtype string as stored, e.g. "<f4", "|b1", "<U6", "|O"
  std::vector<std::int64_t> shape;
  bool fortran_order = false;
};
std::vector<NpyInfo> inspect_npz(const std::filesystem::path& path);  // in archive order
NpyInfo inspect_npy(const std::filesystem::path& path);
// "(2, 3)", "()" — numpy's spelling of a shape.
std::string shape_string(const std::vector<std::int64_t>& shape);

}  // namespace dama::io
