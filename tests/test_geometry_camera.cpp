#include <gtest/gtest.h>

#include <cmath>

#include "dama/core/error.h"
#include "dama/geometry/camera.h"
#include "support/test_support.h"

using namespace dama::geometry;

TEST(Camera, LookAtProjectsTargetToPrincipalPoint) {
  const Camera cam = look_at({0, 1, 2}, {0, 1, 0}, {0, 1, 0}, 60.0, 640, 480);
  const Vec3 p = cam.project({0, 1, 0});
  EXPECT_NEAR(p.x, 320.0, 1e-9);
  EXPECT_NEAR(p.y, 240.0, 1e-9);
  EXPECT_NEAR(p.z, 2.0, 1e-12);
  // World up projects upwards in the image (smaller row index).
  EXPECT_LT(cam.project({0, 1.1, 0}).y, 240.0);
  // Seen from the front (+z), world +x (the body's left) is on the image's right.
  EXPECT_GT(cam.project({0.1, 1, 0}).x, 320.0);
  dama::geometry::validate_camera(cam, "cam");
}

TEST(Camera, UnprojectInvertsProject) {
  Camera cam = look_at({1, 0.5, 2}, {0, 0.9, 0}, {0, 1, 0}, 50.0, 300, 200);
  cam.K[2] += 13.5;  // off-centre principal point
  const Vec3 w{0.2, 1.1, -0.1};
  const Vec3 p = cam.project(w);
  const Vec3 back = cam.unproject(p.x, p.y, p.z);
  EXPECT_NEAR(back.x, w.x, 1e-9);
  EXPECT_NEAR(back.y, w.y, 1e-9);
  EXPECT_NEAR(back.z, w.z, 1e-9);
  const Vec3 c = cam.centre();
  EXPECT_NEAR(c.x, 1.0, 1e-12);
  EXPECT_NEAR(c.z, 2.0, 1e-12);
}

TEST(Camera, OrbitCamerasAreEvenlySpacedAndLookAtTarget) {
  OrbitSpec spec;
  spec.count = 8;
  spec.radius = 1.5;
  spec.target = {0, 0.3, 0};
  const auto cams = orbit_cameras(spec);
  ASSERT_EQ(cams.size(), 8u);
  EXPECT_EQ(cams[3].name, "view_003");
  for (const auto& cam : cams) {
    const Vec3 c = cam.centre();
    EXPECT_NEAR(std::hypot(c.x, c.z), 1.5, 1e-9);
    const Vec3 p = cam.project(spec.target);
    EXPECT_NEAR(p.x, spec.width / 2.0, 1e-6);
    EXPECT_NEAR(p.y, spec.height / 2.0, 1e-6);
  }
  EXPECT_NEAR(cams[0].centre().z, 1.5, 1e-9);  // azimuth 0 is in front of the body (+z)
}

TEST(Camera, ValidateRejectsNonRigidAndNonFinite) {
  Camera cam = look_at({0, 0, 2}, {0, 0, 0}, {0, 1, 0}, 60.0, 64, 64);
  Camera scaled = cam;
  scaled.world_to_camera[0] *= 1.1;
  EXPECT_DAMA_ERROR(validate_camera(scaled, "cameras[2]"), "cameras[2]");
  Camera nan = cam;
  nan.K[0] = NAN;
  EXPECT_DAMA_ERROR(validate_camera(nan, "cam"), "non-finite");
  Camera empty = cam;
  empty.width = 0;
  EXPECT_DAMA_ERROR(validate_camera(empty, "cam"), "size");
}
