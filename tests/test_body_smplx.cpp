// SMPL-X loading and LBS against a deliberately naive per-vertex implementation, on small
// random models written by real numpy in the SMPL-X npz layout.
#include <ATen/ATen.h>
#include <ATen/core/grad_mode.h>
#include <gtest/gtest.h>
#include <torch/cuda.h>

#include <array>
#include <cmath>
#include <vector>

#include "dama/body/body_model.h"
#include "dama/body/skeleton.h"
#include "dama/body/smplx.h"
#include "dama/core/error.h"
#include "dama/geometry/rotation.h"
#include "dama/geometry/subdivision.h"
#include "dama/io/npz.h"
#include "support/test_support.h"

using namespace dama::body;
namespace fs = std::filesystem;

namespace {

// Writes SMPLX_NEUTRAL.npz (v1.1 layout: 400 shape directions, uint32 faces, kintree root
// 2^32-1, object arrays) and SMPLX_MALE.npz (v1.0: 20 directions, Fortran order, float32).
void write_models(const fs::path& dir) {
  const std::string script = R"(
import numpy as np
rng = np.random.default_rng(7)
V, F = 300, 500
parents = [-1,0,0,0,1,2,3,4,5,6,7,8,9,9,9,12,13,14,16,17,18,19,15,15,15,20,25,26,20,28,29,20,31,32,20,34,35,20,37,38,21,40,41,21,43,44,21,46,47,21,49,50,21,52,53]
def model(S, fortran, dtype):
    vt = rng.normal(size=(V, 3)) * 0.3
    jr = rng.random((55, V)) ** 8
    jr /= jr.sum(1, keepdims=True)
    w = np.zeros((V, 55))
    for v in range(V):
        js = rng.choice(55, 4, replace=False)
        w[v, js] = rng.random(4)
    w /= w.sum(1, keepdims=True)
    kin = np.zeros((2, 55), dtype=np.uint32)
    kin[0] = np.array([p % 2**32 for p in parents], dtype=np.uint64).astype(np.uint32)
    kin[1] = np.arange(55)
    d = dict(v_template=vt.astype(dtype), f=np.array([rng.choice(V, 3, replace=False) for _ in range(F)]).astype(np.uint32),
             J_regressor=jr.astype(dtype), weights=w.astype(dtype),
             shapedirs=(rng.normal(size=(V, 3, S)) * 0.01).astype(dtype),
             posedirs=(rng.normal(size=(V, 3, 486)) * 0.01).astype(dtype), kintree_table=kin,
             hands_componentsl=rng.normal(size=(45, 45)).astype(dtype) * 0.2,
             hands_componentsr=rng.normal(size=(45, 45)).astype(dtype) * 0.2,
             hands_meanl=rng.normal(size=45).astype(dtype) * 0.1,
             hands_meanr=rng.normal(size=45).astype(dtype) * 0.1)
    if fortran:
        d = {k: np.asfortranarray(a) for k, a in d.items()}
    return d
import sys
out = sys.argv[1] if len(sys.argv) > 1 else '.'
m = model(400, False, np.float64)
m['part2num'] = np.array({'body': 1}, dtype=object)
np.savez(')" + (dir / "SMPLX_NEUTRAL.npz").string() +
                             R"(', **m)
np.savez_compressed(')" + (dir / "SMPLX_MALE.npz").string() +
                             R"(', **model(20, True, np.float32))
)";
  std::string output;
  ASSERT_EQ(dama::test::run_python(script, &output), 0) << output;
}

using Mat4 = std::array<double, 16>;

Mat4 mul(const Mat4& a, const Mat4& b) {
  Mat4 c{};
  for (int r = 0; r < 4; ++r) {
    for (int k = 0; k < 4; ++k) {
      for (int col = 0; col < 4; ++col) c[4 * r + col] += a[4 * r + k] * b[4 * k + col];
    }
  }
  return c;
}

std::array<double, 9> rodrigues(const double* r) {
  const double theta = std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
  if (theta < 1e-15) return {1, 0, 0, 0, 1, 0, 0, 0, 1};
  const double x = r[0] / theta, y = r[1] / theta, z = r[2] / theta;
  const double c = std::cos(theta), s = std::sin(theta), C = 1 - c;
  return {c + x * x * C,     x * y * C - z * s, x * z * C + y * s, y * x * C + z * s, c + y * y * C,
          y * z * C - x * s, z * x * C - y * s, z * y * C + x * s, c + z * z * C};
}

struct NaiveModel {
  int64_t V = 0, S = 0;
  std::vector<double> vt, jr, w, sd, pd, hcl, hcr, hml, hmr;
  std::vector<int64_t> parents;
};

std::vector<double> to_vec(const at::Tensor& t) {
  const at::Tensor d = t.to(at::kDouble).contiguous();
  return std::vector<double>(d.data_ptr<double>(), d.data_ptr<double>() + d.numel());
}

NaiveModel read_naive(const fs::path& file) {
  dama::io::NpzReadOptions opts;
  opts.skip_object_arrays = true;
  const auto npz = dama::io::read_npz(file, opts);
  NaiveModel m;
  m.V = npz.get("v_template").size(0);
  m.S = npz.get("shapedirs").size(2);
  m.vt = to_vec(npz.get("v_template"));
  m.jr = to_vec(npz.get("J_regressor"));
  m.w = to_vec(npz.get("weights"));
  m.sd = to_vec(npz.get("shapedirs"));
  m.pd = to_vec(npz.get("posedirs"));
  m.hcl = to_vec(npz.get("hands_componentsl"));
  m.hcr = to_vec(npz.get("hands_componentsr"));
  m.hml = to_vec(npz.get("hands_meanl"));
  m.hmr = to_vec(npz.get("hands_meanr"));
  m.parents = joint_parents();
  return m;
}

// Reference LBS, one vertex at a time in double precision, following REFERENCE.md §D.
std::vector<double> naive_pose(const NaiveModel& m, const BodyParams& p, bool flat_hand_mean) {
  const int64_t V = m.V, J = 55;
  const int64_t shape_dims = m.S >= 400 ? 300 : 10, expr_offset = m.S >= 400 ? 300 : 10;
  const std::vector<double> betas = to_vec(p.betas), expr = to_vec(p.expression);
  // Full pose with hands decoded.
  std::vector<double> pose(165, 0.0);
  auto copy = [&](const at::Tensor& t, int64_t at) {
    const auto v = to_vec(t);
    for (size_t i = 0; i < v.size(); ++i) pose[at + i] = v[i];
  };
  copy(p.global_orient, 0);
  copy(p.body_pose, 3);
  copy(p.jaw_pose, 66);
  copy(p.leye_pose, 69);
  copy(p.reye_pose, 72);
  auto hand = [&](const at::Tensor& t, const std::vector<double>& comps,
                  const std::vector<double>& mean, int64_t at) {
    const auto c = to_vec(t);
    for (int64_t i = 0; i < 45; ++i) {
      double v = 0;
      if (c.size() == 45) {
        v = c[i];
      } else {
        for (size_t k = 0; k < c.size(); ++k) v += c[k] * comps[k * 45 + i];
      }
      pose[at + i] = v + (flat_hand_mean ? 0.0 : mean[i]);
    }
  };
  hand(p.left_hand_pose, m.hcl, m.hml, 75);
  hand(p.right_hand_pose, m.hcr, m.hmr, 120);
  // Shape.
  std::vector<double> vs(m.vt);
  for (int64_t v = 0; v < V; ++v) {
    for (int c = 0; c < 3; ++c) {
      double acc = 0;
      for (size_t s = 0; s < betas.size() && static_cast<int64_t>(s) < shape_dims; ++s) {
        acc += m.sd[(v * 3 + c) * m.S + s] * betas[s];
      }
      for (size_t e = 0; e < expr.size() && static_cast<int64_t>(e) < m.S - expr_offset; ++e) {
        acc += m.sd[(v * 3 + c) * m.S + expr_offset + e] * expr[e];
      }
      vs[3 * v + c] += acc;
    }
  }
  // Joints.
  std::vector<double> joints(3 * J, 0.0);
  for (int64_t j = 0; j < J; ++j) {
    for (int64_t v = 0; v < V; ++v) {
      for (int c = 0; c < 3; ++c) joints[3 * j + c] += m.jr[j * V + v] * vs[3 * v + c];
    }
  }
  // Rotations, pose feature, pose correctives.
  std::vector<std::array<double, 9>> R(J);
  for (int64_t j = 0; j < J; ++j) R[j] = rodrigues(&pose[3 * j]);
  std::vector<double> feature;
  for (int64_t j = 1; j < J; ++j) {
    for (int k = 0; k < 9; ++k) feature.push_back(R[j][k] - (k % 4 == 0 ? 1.0 : 0.0));
  }
  std::vector<double> vp(vs);
  for (int64_t v = 0; v < V; ++v) {
    for (int c = 0; c < 3; ++c) {
      for (int64_t k = 0; k < 486; ++k) vp[3 * v + c] += m.pd[(v * 3 + c) * 486 + k] * feature[k];
    }
  }
  // Chain and skinning transforms.
  std::vector<Mat4> G(J), A(J);
  for (int64_t j = 0; j < J; ++j) {
    Mat4 local{};
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) local[4 * r + c] = R[j][3 * r + c];
      const double parent_j = m.parents[j] >= 0 ? joints[3 * m.parents[j] + r] : 0.0;
      local[4 * r + 3] = joints[3 * j + r] - parent_j;
    }
    local[15] = 1;
    G[j] = m.parents[j] >= 0 ? mul(G[m.parents[j]], local) : local;
    Mat4 shift{1, 0, 0, -joints[3 * j],     0, 1, 0, -joints[3 * j + 1],
               0, 0, 1, -joints[3 * j + 2], 0, 0, 0, 1};
    A[j] = mul(G[j], shift);
  }
  const std::vector<double> t = to_vec(p.transl);
  std::vector<double> out(3 * V, 0.0);
  for (int64_t v = 0; v < V; ++v) {
    for (int64_t j = 0; j < J; ++j) {
      const double wj = m.w[v * J + j];
      if (wj == 0) continue;
      for (int r = 0; r < 3; ++r) {
        out[3 * v + r] += wj * (A[j][4 * r] * vp[3 * v] + A[j][4 * r + 1] * vp[3 * v + 1] +
                                A[j][4 * r + 2] * vp[3 * v + 2] + A[j][4 * r + 3]);
      }
    }
    for (int r = 0; r < 3; ++r) out[3 * v + r] += t[r];
  }
  return out;
}

BodyParams random_params(uint64_t seed, int64_t num_betas, int64_t pca) {
  at::manual_seed(seed);
  BodyParams p;
  p.betas = at::randn({num_betas});
  p.expression = at::randn({10});
  p.global_orient = at::randn({3}) * 0.8;
  p.body_pose = at::randn({63}) * 0.4;
  p.jaw_pose = at::randn({3}) * 0.2;
  p.leye_pose = at::randn({3}) * 0.2;
  p.reye_pose = at::randn({3}) * 0.2;
  p.left_hand_pose = pca > 0 ? at::randn({pca}) : at::randn({45}) * 0.3;
  p.right_hand_pose = pca > 0 ? at::randn({pca}) : at::randn({45}) * 0.3;
  p.transl = at::randn({3});
  return p;
}

class Smplx : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new dama::test::TempDir("dama_smplx");
    write_models(dir_->path());
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  static dama::test::TempDir* dir_;
};
dama::test::TempDir* Smplx::dir_ = nullptr;

double max_abs_diff(const at::Tensor& a, const std::vector<double>& b) {
  const auto av = to_vec(a);
  double m = 0;
  for (size_t i = 0; i < av.size(); ++i) m = std::max(m, std::abs(av[i] - b[i]));
  return m;
}

}  // namespace

TEST_F(Smplx, PoseMatchesNaiveReferenceV11) {
  const NaiveModel naive = read_naive(dir_->path() / "SMPLX_NEUTRAL.npz");
  for (bool flat : {false, true}) {
    SmplxOptions opt;
    opt.flat_hand_mean = flat;
    const BodyModel model = load_smplx(dir_->path(), opt);
    EXPECT_EQ(model.num_vertices(), 300);
    EXPECT_EQ(model.num_betas(), 16);
    EXPECT_EQ(model.num_expression(), 10);
    for (int64_t pca : {0, 6}) {
      const BodyParams p = random_params(pca + (flat ? 100 : 0), 16, pca);
      const PosedBody posed = model.pose(p);
      EXPECT_LT(max_abs_diff(posed.vertices, naive_pose(naive, p, flat)), 2e-5)
          << "flat " << flat << " pca " << pca;
    }
  }
}

TEST_F(Smplx, OnACudaDevicePosingGivesTheCpuBody) {
  if (!torch::cuda::is_available()) GTEST_SKIP() << "libtorch sees no CUDA device";
  const BodyModel model = load_smplx(dir_->path(), SmplxOptions());
  const BodyModel on_gpu = model.to_device(at::Device(at::kCUDA, 0));
  EXPECT_TRUE(on_gpu.faces().is_cuda());
  EXPECT_TRUE(model.faces().is_cpu());           // the original stays where it was
  const BodyParams p = random_params(5, 16, 6);  // PCA hands: the basis is on the device too
  const PosedBody cpu = model.pose(p), gpu = on_gpu.pose(p);
  ASSERT_TRUE(gpu.vertices.is_cuda());
  auto apart = [](const at::Tensor& a, const at::Tensor& b) {
    return (a.cpu() - b).abs().max().item<double>();
  };
  EXPECT_LT(apart(gpu.vertices, cpu.vertices), 1e-5);
  EXPECT_LT(apart(gpu.normals, cpu.normals), 1e-4);
  EXPECT_LT(apart(gpu.joint_transforms, cpu.joint_transforms), 1e-5);
}

TEST_F(Smplx, PoseMatchesNaiveReferenceV10FortranFloat32) {
  SmplxOptions opt;
  opt.gender = "male";
  const BodyModel model = load_smplx(dir_->path(), opt);
  EXPECT_EQ(model.num_betas(), 10);  // v1.0: 10 shape + 10 expression directions
  EXPECT_EQ(model.num_expression(), 10);
  const NaiveModel naive = read_naive(dir_->path() / "SMPLX_MALE.npz");
  const BodyParams p = random_params(3, 10, 0);
  EXPECT_LT(max_abs_diff(model.pose(p).vertices, naive_pose(naive, p, false)), 2e-5);
  // Batched posing gives the same result frame by frame.
  const BodyParams q = random_params(4, 10, 12);
  const PosedBody batch = model.pose_batch({p, q});
  EXPECT_TRUE(at::allclose(batch.vertices[0], model.pose(p).vertices, 1e-5, 1e-6));
  EXPECT_TRUE(at::allclose(batch.vertices[1], model.pose(q).vertices, 1e-5, 1e-6));
}

TEST_F(Smplx, Invariants) {
  SmplxOptions flat;
  flat.flat_hand_mean = true;
  const BodyModel model = load_smplx(dir_->path() / "SMPLX_NEUTRAL.npz", flat);
  const BodyParams zero;
  const PosedBody rest = model.pose(zero);
  EXPECT_TRUE(at::allclose(rest.vertices, model.template_vertices(), 1e-6, 1e-6));

  // Translation only shifts.
  BodyParams p = random_params(11, 10, 0);
  BodyParams moved = p;
  moved.transl = p.transl + at::tensor({0.5f, -1.0f, 2.0f});
  const at::Tensor shift =
      model.pose(moved).vertices - model.pose(p).vertices - at::tensor({0.5f, -1.0f, 2.0f});
  EXPECT_LT(shift.abs().max().item<float>(), 1e-5);

  // A global rotation rotates about the pelvis.
  BodyParams spun = p;
  spun.global_orient = at::tensor({0.3f, -1.1f, 0.4f});
  BodyParams unspun = p;
  unspun.global_orient = at::zeros({3});
  unspun.transl = at::zeros({3});
  spun.transl = at::zeros({3});
  const at::Tensor R = dama::geometry::axis_angle_to_matrix(spun.global_orient.to(at::kDouble));
  const at::Tensor pelvis = model.rest_joints(p)[0].to(at::kDouble);
  const at::Tensor expect =
      at::matmul(model.pose(unspun).vertices.to(at::kDouble) - pelvis, R.t()) + pelvis;
  EXPECT_TRUE(at::allclose(model.pose(spun).vertices.to(at::kDouble), expect, 1e-5, 1e-5));
  EXPECT_TRUE(at::allclose(model.pose(spun).joints[0], pelvis.to(at::kFloat), 1e-5, 1e-6));

  // Pose blend shapes vanish at zero pose (with shape), and only there.
  SmplxOptions no_correctives = flat;
  no_correctives.pose_correctives = false;
  const BodyModel plain = load_smplx(dir_->path(), no_correctives);
  BodyParams shaped;
  shaped.betas = at::randn({10});
  EXPECT_TRUE(at::allclose(model.pose(shaped).vertices, plain.pose(shaped).vertices, 1e-6, 1e-6));
  EXPECT_FALSE(at::allclose(model.pose(p).vertices, plain.pose(p).vertices, 1e-4, 1e-4));

  // Joint transforms place each joint at its posed position.
  const PosedBody posed = model.pose(p);
  EXPECT_TRUE(at::allclose(posed.joint_transforms.narrow(1, 0, 3).select(2, 3), posed.joints));
}

TEST_F(Smplx, SubdividedModelPosesConsistently) {
  const BodyParams p = random_params(21, 16, 0);
  for (bool correctives : {true, false}) {
    SmplxOptions opt;
    opt.pose_correctives = correctives;
    const BodyModel model = load_smplx(dir_->path(), opt);
    const BodyModel sub = model.subdivided(1);
    const int64_t V = model.num_vertices();
    EXPECT_EQ(sub.num_faces(), 4 * model.num_faces());
    const dama::geometry::Subdivision map =
        dama::geometry::subdivide_midpoint(model.template_vertices(), model.faces());
    // Blend shapes commute exactly with subdivision.
    EXPECT_TRUE(at::allclose(sub.shaped_vertices(p), map.interpolate(model.shaped_vertices(p)),
                             1e-6, 1e-6));
    const PosedBody a = model.pose(p);
    const PosedBody b = sub.pose(p);
    // Old vertices: identical weights and correctives, so identical positions.
    EXPECT_TRUE(at::allclose(b.vertices.narrow(0, 0, V), a.vertices, 1e-5, 1e-5));
    if (correctives) continue;
    // New vertex m of edge (a, b): T_m p_m − (T_a p_a + T_b p_b)/2 = −¼ (T_a − T_b)(p_a − p_b)
    // with T the blended transforms and p the shaped rest positions: LBS of averaged weights
    // equals the average of LBS exactly where both ends share their transform.
    const at::Tensor ia = map.vertex_parents.select(1, 0).narrow(0, V, map.vertices.size(0) - V);
    const at::Tensor ib = map.vertex_parents.select(1, 1).narrow(0, V, map.vertices.size(0) - V);
    const at::Tensor T = at::matmul(model.skinning_weights().to(at::kDouble),
                                    a.skinning_transforms.reshape({55, 16}).to(at::kDouble))
                             .reshape({V, 4, 4})
                             .narrow(1, 0, 3)
                             .narrow(2, 0, 3);
    const at::Tensor rest = model.shaped_vertices(p).to(at::kDouble);
    const at::Tensor dR = T.index_select(0, ia) - T.index_select(0, ib);
    const at::Tensor dp = rest.index_select(0, ia) - rest.index_select(0, ib);
    const at::Tensor va = a.vertices.to(at::kDouble);
    const at::Tensor predicted = 0.5 * (va.index_select(0, ia) + va.index_select(0, ib)) -
                                 0.25 * at::matmul(dR, dp.unsqueeze(-1)).squeeze(-1);
    EXPECT_TRUE(
        at::allclose(b.vertices.narrow(0, V, ia.size(0)).to(at::kDouble), predicted, 1e-5, 1e-5));
  }
}

TEST_F(Smplx, ForwardIsDifferentiable) {
  const BodyModel model = load_smplx(dir_->path());
  at::manual_seed(13);
  const at::Tensor pose = (at::randn({1, 55, 3}, at::kDouble) * 0.3).requires_grad_(true);
  const at::Tensor shape = at::randn({1, 26}, at::kDouble).requires_grad_(true);
  const at::Tensor transl = at::randn({1, 3}, at::kDouble).requires_grad_(true);
  const at::Tensor probe = at::randn({1, model.num_vertices(), 3}, at::kDouble);
  auto loss = [&](const at::Tensor& p, const at::Tensor& s, const at::Tensor& t) {
    return (model.forward(p, s, t).vertices * probe).sum();
  };
  loss(pose, shape, transl).backward();
  // Central differences on a few coordinates of each input.
  const double h = 1e-6;
  for (const auto& [input, grad] :
       {std::make_pair(pose, pose.grad()), std::make_pair(shape, shape.grad()),
        std::make_pair(transl, transl.grad())}) {
    for (int64_t k : {int64_t{0}, int64_t{2}}) {
      const at::Tensor base = input.detach().clone();
      at::Tensor plus = base.clone(), minus = base.clone();
      plus.view({-1})[k] += h;
      minus.view({-1})[k] -= h;
      auto eval = [&](const at::Tensor& x) {
        at::NoGradGuard no_grad;
        return loss(input.is_same(pose) ? x : pose.detach(),
                    input.is_same(shape) ? x : shape.detach(),
                    input.is_same(transl) ? x : transl.detach())
            .item<double>();
      };
      const double numeric = (eval(plus) - eval(minus)) / (2 * h);
      EXPECT_NEAR(grad.view({-1})[k].item<double>(), numeric, 1e-5 * (1 + std::abs(numeric)));
    }
  }
}

TEST_F(Smplx, MissingModelSaysWhereSmplxComesFrom) {
  const fs::path missing = dir_->path() / "nowhere";
  EXPECT_DAMA_ERROR(load_smplx(missing), "smpl-x.is.tue.mpg.de");
  EXPECT_DAMA_ERROR(load_smplx(missing), (missing / "SMPLX_NEUTRAL.npz").string());
  SmplxOptions female;
  female.gender = "female";
  EXPECT_DAMA_ERROR(load_smplx(dir_->path(), female), "SMPLX_FEMALE.npz");
}

TEST_F(Smplx, BrokenFilesNameTheFile) {
  const fs::path bad = dir_->path() / "bad.npz";
  std::string out;
  ASSERT_EQ(dama::test::run_python("import numpy as np\nnp.savez('" + bad.string() +
                                       "', v_template=np.zeros((4,3)), f=np.zeros((1,3),int))",
                                   &out),
            0)
      << out;
  EXPECT_DAMA_ERROR(load_smplx(bad), "bad.npz");
  EXPECT_DAMA_ERROR(load_smplx(bad), "J_regressor");
}
