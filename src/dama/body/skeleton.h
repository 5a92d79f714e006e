#pragma once
// SMPL-X's 55-joint kinematic tree (REFERENCE.md §D), shared by every body model in dama.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace dama::body {

constexpr int64_t kNumJoints = 55;
constexpr int64_t kNumBodyJoints = 21;         // body_pose joints 1..21 (pelvis excluded)
constexpr int64_t kNumHandJoints = 15;         // per hand
constexpr int64_t kPoseSize = 3 * kNumJoints;  // 165: AMASS SMPL-X `poses` width

// Joint ids in SMPL-X order.
enum Joint : int64_t {
  kPelvis = 0,
  kLeftHip,
  kRightHip,
  kSpine1,
  kLeftKnee,
  kRightKnee,
  kSpine2,
  kLeftAnkle,
  kRightAnkle,
  kSpine3,
  kLeftFoot,
  kRightFoot,
  kNeck,
  kLeftCollar,
  kRightCollar,
  kHead,
  kLeftShoulder,
  kRightShoulder,
  kLeftElbow,
  kRightElbow,
  kLeftWrist,
  kRightWrist,
  kJaw,
  kLeftEye,
  kRightEye,
  kLeftHandFirst = 25,   // left_index1; 15 per hand: index, middle, pinky, ring, thumb (1..3)
  kRightHandFirst = 40,  // right_index1
};

// Finger order within a hand block of 15 joints.
enum Finger : int64_t { kIndex = 0, kMiddle = 1, kPinky = 2, kRing = 3, kThumb = 4 };
// Joint id of finger `finger`, phalanx `segment` (0..2) of the left or right hand.
constexpr int64_t finger_joint(bool left, int64_t finger, int64_t segment) {
  return (left ? kLeftHandFirst : kRightHandFirst) + 3 * finger + segment;
}

const std::vector<std::string>& joint_names();  // 55 names, SMPL-X spelling
const std::vector<int64_t>& joint_parents();    // 55 parents, −1 for the pelvis
// Index of a joint by name; −1 if unknown.
int64_t joint_index(const std::string& name);

}  // namespace dama::body
