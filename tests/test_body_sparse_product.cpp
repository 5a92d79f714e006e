// The sparse product of the pose correctives and vertex normals: forward, gradient (against the
// dense product with autograd, and finite differences) and device/dtype copies.
#include <ATen/ATen.h>
#include <gtest/gtest.h>
#include <torch/torch.h>

#include "dama/body/sparse_product.h"
#include "dama/core/error.h"

using dama::body::SparseMatrix;

namespace {

// (M,N) COO with repeated entries (summed by coalescing) and some empty rows and columns.
at::Tensor random_sparse(int64_t m, int64_t n, int64_t entries, at::ScalarType dtype) {
  at::manual_seed(3);
  const at::Tensor rows = at::randint(0, m - 2, {entries}, at::kLong);  // rows M−2, M−1 empty
  const at::Tensor cols = at::randint(0, n - 1, {entries}, at::kLong);  // column N−1 empty
  const at::Tensor repeated = at::stack({rows.narrow(0, 0, 5), cols.narrow(0, 0, 5)});
  return at::sparse_coo_tensor(at::cat({at::stack({rows, cols}), repeated}, 1),
                               at::randn({entries + 5}, at::kDouble).to(dtype), {m, n});
}

}  // namespace

TEST(SparseProduct, MatchesTheDenseProductAndItsGradient) {
  for (const auto dtype : {at::kDouble, at::kFloat}) {
    const at::Tensor coo = random_sparse(300, 40, 900, dtype);
    const at::Tensor dense = coo.to_dense();
    const SparseMatrix a(coo);
    const at::Tensor x = at::randn({40, 3}, at::TensorOptions(dtype)).requires_grad_(true);
    const at::Tensor probe = at::randn({300, 3}, at::TensorOptions(dtype));
    const at::Tensor y = a.times(x);
    const double tol = dtype == at::kDouble ? 1e-12 : 1e-5;
    EXPECT_TRUE(at::allclose(y, at::mm(dense, x), tol, tol));
    (y * probe).sum().backward();
    const at::Tensor reference = x.detach().clone().requires_grad_(true);
    (at::mm(dense, reference) * probe).sum().backward();
    EXPECT_TRUE(at::allclose(x.grad(), reference.grad(), tol, tol)) << dtype;
    if (dtype != at::kDouble) continue;
    const double h = 1e-6;
    for (int64_t k : {0, 17, 61}) {
      at::Tensor plus = x.detach().clone(), minus = x.detach().clone();
      plus.view({-1})[k] += h;
      minus.view({-1})[k] -= h;
      const double numeric =
          ((a.times(plus) * probe).sum() - (a.times(minus) * probe).sum()).item<double>() / (2 * h);
      EXPECT_NEAR(x.grad().view({-1})[k].item<double>(), numeric, 1e-7) << k;
    }
  }
}

TEST(SparseProduct, AConvertedCopyKeepsEveryEntry) {
  const at::Tensor coo = random_sparse(50, 20, 200, at::kFloat);
  const SparseMatrix a(coo);
  const SparseMatrix d = a.to(at::kCPU, at::kDouble);
  EXPECT_EQ(d.coo().scalar_type(), at::kDouble);
  EXPECT_TRUE(d.coo().is_coalesced());
  const at::Tensor x = at::randn({20, 2}, at::kDouble);
  EXPECT_TRUE(at::allclose(d.times(x), at::mm(coo.to_dense().to(at::kDouble), x), 1e-6, 1e-6));
  EXPECT_TRUE(a.to(at::kCPU, at::kFloat).coo().is_same(a.coo()));  // no copy
}

TEST(SparseProduct, RefusesAMismatchedRightHandSide) {
  const SparseMatrix a(random_sparse(10, 6, 20, at::kFloat));
  EXPECT_THROW(a.times(at::zeros({5, 2})), dama::Error);
  EXPECT_THROW(a.times(at::zeros({6})), dama::Error);
  EXPECT_THROW(SparseMatrix().times(at::zeros({6, 1})), dama::Error);
}

TEST(SparseProduct, OnACudaDeviceItIsTheCpuProduct) {
  if (!torch::cuda::is_available()) GTEST_SKIP() << "libtorch sees no CUDA device";
  const SparseMatrix a(random_sparse(300, 40, 900, at::kFloat));
  const SparseMatrix on_gpu = a.to(at::kCUDA, at::kFloat);
  const at::Tensor x = at::randn({40, 3}).requires_grad_(true);
  const at::Tensor xg = x.detach().to(at::kCUDA).requires_grad_(true);
  const at::Tensor probe = at::randn({300, 3});
  (a.times(x) * probe).sum().backward();
  const at::Tensor yg = on_gpu.times(xg);
  (yg * probe.to(at::kCUDA)).sum().backward();
  EXPECT_TRUE(at::allclose(yg.cpu(), a.times(x.detach()), 1e-5, 1e-5));
  EXPECT_TRUE(at::allclose(xg.grad().cpu(), x.grad(), 1e-5, 1e-5));
}
