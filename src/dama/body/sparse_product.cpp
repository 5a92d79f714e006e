// The autograd boundary (SparseProductFunction) over plain row loops (multiply_rows).
#include "dama/body/sparse_product.h"

#include <ATen/ATen.h>
#include <ATen/Parallel.h>
#include <torch/autograd.h>

#include <algorithm>
#include <utility>
#include <vector>

#include "dama/core/error.h"

namespace dama::body {
namespace {

using Rows = SparseMatrix::Rows;

Rows compressed_rows(const at::Tensor& coo) {
  Rows r{coo.coalesce(), at::Tensor()};
  const at::Tensor rows = r.coo.indices().select(0, 0).to(at::kCPU).contiguous();
  std::vector<int64_t> starts(static_cast<size_t>(r.coo.size(0)) + 1, 0);
  const int64_t* row = rows.data_ptr<int64_t>();
  for (int64_t k = 0; k < rows.numel(); ++k) ++starts[static_cast<size_t>(row[k]) + 1];
  for (size_t i = 1; i < starts.size(); ++i) starts[i] += starts[i - 1];
  r.starts = at::tensor(starts, at::kLong).to(coo.device());
  return r;
}

// y (R,B) = A x for x (C,B) contiguous: a row of y per task.
template <typename S>
void multiply_rows(const Rows& a, const S* x, int64_t columns, S* y) {
  const at::Tensor indices = a.coo.indices();  // (2,nnz), contiguous after coalesce
  const int64_t* col = indices.data_ptr<int64_t>() + indices.stride(0);
  const at::Tensor values = a.coo.values().contiguous();
  const S* val = values.data_ptr<S>();
  const int64_t* start = a.starts.data_ptr<int64_t>();
  const int64_t rows = a.coo.size(0);
  const int64_t per_row = std::max<int64_t>(1, values.numel() / std::max<int64_t>(1, rows));
  at::parallel_for(0, rows, std::max<int64_t>(1, 16384 / per_row), [&](int64_t begin, int64_t end) {
    for (int64_t r = begin; r < end; ++r) {
      S* out = y + r * columns;
      for (int64_t b = 0; b < columns; ++b) out[b] = 0;
      for (int64_t k = start[r]; k < start[r + 1]; ++k) {
        const S* in = x + col[k] * columns;
        for (int64_t b = 0; b < columns; ++b) out[b] += val[k] * in[b];
      }
    }
  });
}

at::Tensor product(const Rows& a, const at::Tensor& x) {
  if (x.is_cuda()) return at::mm(a.coo, x);
  const at::Tensor xc = x.contiguous();
  at::Tensor y = at::empty({a.coo.size(0), x.size(1)}, x.options());
  AT_DISPATCH_FLOATING_TYPES(x.scalar_type(), "sparse_product", [&] {
    multiply_rows<scalar_t>(a, xc.data_ptr<scalar_t>(), x.size(1), y.data_ptr<scalar_t>());
  });
  return y;
}

class SparseProductFunction : public torch::autograd::Function<SparseProductFunction> {
 public:
  static at::Tensor forward(torch::autograd::AutogradContext* ctx, const at::Tensor& x,
                            const Rows* a, const Rows* a_t) {
    ctx->saved_data["coo_t"] = a_t->coo;
    ctx->saved_data["starts_t"] = a_t->starts;
    return product(*a, x);
  }
  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grad) {
    const Rows a_t{ctx->saved_data["coo_t"].toTensor(), ctx->saved_data["starts_t"].toTensor()};
    return {product(a_t, grad[0]), at::Tensor(), at::Tensor()};
  }
};

}  // namespace

SparseMatrix::SparseMatrix(const at::Tensor& coo)
    : forward_(compressed_rows(coo)), transposed_(compressed_rows(coo.coalesce().t())) {}

SparseMatrix SparseMatrix::to(at::Device device, at::ScalarType dtype) const {
  if (!defined() || (coo().device() == device && coo().scalar_type() == dtype)) return *this;
  SparseMatrix m;
  for (auto [from, into] : {std::pair{&forward_, &m.forward_}, {&transposed_, &m.transposed_}}) {
    *into = {from->coo.to(device, dtype).coalesce(), from->starts.to(device)};
  }
  return m;
}

at::Tensor SparseMatrix::times(const at::Tensor& x) const {
  require(defined() && x.dim() == 2 && x.size(0) == coo().size(1), "sparse product",
          "a (N,B) right-hand side for an (M,N) matrix");
  return SparseProductFunction::apply(x, &forward_, &transposed_);
}

}  // namespace dama::body
