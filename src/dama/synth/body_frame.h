#pragma once
// The body as the garment generator sees it: a refined (midpoint-subdivided) posed surface with,
// per vertex, its rest-pose position, the body part it belongs to (from the skinning weights),
// coordinates along and around that part (from the rest-pose skeleton) and a smoothed normal
// field along which every garment layer is displaced.
#include <ATen/core/Tensor.h>

#include <array>
#include <cstdint>
#include <vector>

#include "dama/geometry/subdivision.h"
#include "dama/geometry/vec.h"

namespace dama::synth {

// What the scene builder passes in (from body::BodyModel, or a stand-in in tests). The joint
// indices are SMPL-X's (REFERENCE.md §D); the 22 body joints must be present.
struct BodySurface {
  at::Tensor
      rest_vertices;  // (V,3) float32 shaped body in the canonical pose (T-pose, y up, +z front)
  at::Tensor posed_vertices;  // (V,3) float32 the same vertices posed
  at::Tensor faces;           // (F,3) int64 closed, outward oriented
  at::Tensor weights;         // (V,J) float32 skinning weights, J ≥ 22
  at::Tensor rest_joints;     // (J,3) float32 canonical joint positions
};

enum class BodyPart : std::uint8_t {
  kHead,
  kNeck,
  kTorso,
  kLeftArm,
  kRightArm,
  kLeftLeg,
  kRightLeg
};
constexpr int kNumBodyParts = 7;

// SMPL-X joint ids used here.
namespace joint {
constexpr int kPelvis = 0, kLeftHip = 1, kRightHip = 2, kSpine1 = 3, kLeftKnee = 4, kRightKnee = 5,
              kSpine2 = 6, kLeftAnkle = 7, kRightAnkle = 8, kSpine3 = 9, kLeftFoot = 10,
              kRightFoot = 11, kNeck = 12, kLeftCollar = 13, kRightCollar = 14, kHead = 15,
              kLeftShoulder = 16, kRightShoulder = 17, kLeftElbow = 18, kRightElbow = 19,
              kLeftWrist = 20, kRightWrist = 21;
}
// Body part of a joint id (hands belong to their arm; jaw and eyes to the head).
BodyPart part_of_joint(int joint);

struct VertexFrame {
  BodyPart part = BodyPart::kTorso;
  geometry::Vec3 rest{};         // rest-pose position
  geometry::Vec3 rest_normal{};  // rest-pose unit normal
  // Limbs: arc length (m) from the limb root joint (shoulder / hip) along the bone chain, ≥ 0;
  // torso, neck, head: height above the pelvis joint.
  double along = 0;
  double around = 0;  // angle (rad, (−π, π]) around the part's axis; 0 at the front / outside
  geometry::Vec3 radial{};  // rest-pose offset from the part's axis (perpendicular to it)
};

// Rest-pose skeleton landmarks the regions are cut by.
struct Skeleton {
  std::vector<geometry::Vec3> joints;  // rest positions, SMPL-X order
  double upper_arm = 0, arm = 0;       // shoulder→elbow, shoulder→wrist (m), mean of both sides
  double thigh = 0, leg = 0;           // hip→knee, hip→ankle
  double crotch_y = 0;                 // rest-pose height of the crotch (where the legs part)
  double hip_y = 0;                    // mean rest-pose height of the hip joints
  double top_y = 0, bottom_y = 0;      // rest-pose extent
  geometry::Vec3 at(int j) const { return joints[static_cast<std::size_t>(j)]; }
};

struct BodyFrame {
  geometry::Subdivision refined;  // refined.vertices: posed (V,3); refined.faces (F,3)
  int64_t num_vertices = 0, num_faces = 0;
  std::vector<geometry::Vec3> posed;          // V
  std::vector<geometry::Vec3> normal;         // V smoothed unit normals (posed)
  std::vector<VertexFrame> frame;             // V
  std::vector<std::array<int64_t, 3>> faces;  // F
  std::vector<int64_t> adj_offsets, adj;      // vertex → neighbouring vertices (CSR)
  std::vector<int64_t> vf_offsets, vf;        // vertex → incident faces (CSR)
  std::vector<int64_t> ff_offsets, ff;        // face → edge-adjacent faces (CSR)
  Skeleton skeleton;

  // Rest-pose face centroid.
  geometry::Vec3 rest_centroid(int64_t f) const;
};

// levels: subdivision levels (≥ 1); normal_smoothing: Laplacian iterations on the normal field.
BodyFrame make_body_frame(const BodySurface& body, int levels = 1, int normal_smoothing = 12);

}  // namespace dama::synth
