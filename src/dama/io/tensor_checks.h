#pragma once
// Small tensor-argument checks shared by the writers (internal to dama_io).
#include <ATen/core/Tensor.h>

#include <sstream>
#include <string>

#include "dama/core/error.h"

namespace dama::io::detail {

inline std::string sizes_text(at::IntArrayRef sizes) {
  std::ostringstream out;
  out << sizes;
  return out.str();
}

// Throws dama::Error(source, "<name> must be (rows,cols) ...") unless `t` is defined, 2-D with
// `cols` columns (and `rows` rows when rows >= 0).
inline void require_matrix(const at::Tensor& t, std::int64_t rows, std::int64_t cols,
                           const std::string& name, const std::string& source) {
  const std::string want = "(" + (rows >= 0 ? std::to_string(rows) : std::string("N")) + "," +
                           std::to_string(cols) + ")";
  require(t.defined(), source, name + " is missing, expected " + want);
  require(t.dim() == 2 && t.size(1) == cols && (rows < 0 || t.size(0) == rows), source,
          name + " must be " + want + ", got " + sizes_text(t.sizes()));
}

}  // namespace dama::io::detail
