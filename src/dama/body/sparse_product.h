#pragma once
// A constant sparse matrix times dense columns, differentiable in the columns: the pose
// correctives of bodies that store them sparse (the built-in body). On the CPU both products
// (forward and transposed) are row loops over a compressed-row copy; libtorch 1.13's own COO
// product there makes a BLAS call per stored entry, and its backward sorts the transpose's
// entries again at every step. On CUDA it is libtorch's sparse product.
#include <ATen/core/Tensor.h>

namespace dama::body {

class SparseMatrix {
 public:
  SparseMatrix() = default;
  // coo: (M,N) sparse COO of any float dtype (coalesced here).
  explicit SparseMatrix(const at::Tensor& coo);

  bool defined() const { return forward_.coo.defined(); }
  const at::Tensor& coo() const { return forward_.coo; }  // (M,N) coalesced
  // The same matrix with its values as `dtype` and everything on `device` (no copy when they
  // already are).
  SparseMatrix to(at::Device device, at::ScalarType dtype) const;

  // A · x for x (N,B) of the matrix's dtype and device: (M,B), differentiable in x.
  at::Tensor times(const at::Tensor& x) const;

  // One orientation: the coalesced COO tensor and its compressed rows.
  struct Rows {
    at::Tensor coo;     // (R,C) sparse, coalesced: entries sorted by row, then column
    at::Tensor starts;  // (R+1) int64: row r's entries are [starts[r], starts[r+1])
  };

 private:
  Rows forward_, transposed_;
};

}  // namespace dama::body
