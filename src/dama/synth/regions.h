#pragma once
// Where each garment sits on the body: its region of refined body faces (cut by skeleton-relative
// heights, sleeve and leg lengths, necklines, hairlines), its intended offset profile (base offset,
// looseness at hems, wrinkles), and the coordinates its pattern is drawn in.
#include <cstdint>
#include <vector>

#include "dama/synth/appearance.h"
#include "dama/synth/body_frame.h"
#include "dama/synth/subject.h"

namespace dama::synth {

struct GarmentRegion {
  GarmentSpec spec;
  std::vector<std::uint8_t> face_in;    // (F) refined body faces the garment covers
  std::vector<std::uint8_t> vertex_in;  // (V) vertices of those faces
  std::vector<float> offset;            // (V) intended offset along the normal field (m), 0 outside
  // Boundary vertices slide along one body edge onto the cut line: vertex v stands for the body
  // point (1 − t)·x_v + t·x_u with u = snap_to[v] (−1: not moved), t = snap_t[v].
  std::vector<int64_t> snap_to;  // (V)
  std::vector<float> snap_t;     // (V)
  int64_t num_faces() const;
  // The body point and unit normal that region vertex v stands for (posed).
  geometry::Vec3 base_point(const BodyFrame& body, int64_t v) const;
  geometry::Vec3 base_normal(const BodyFrame& body, int64_t v) const;
};

// The region and intended offsets of one garment (before layering). Throws dama::Error when the
// region comes out empty (a body without the expected parts).
GarmentRegion make_region(const BodyFrame& body, const GarmentSpec& spec);

// Pattern coordinates of refined body vertex v for garment kind `kind`.
PatternCoords pattern_coords(const BodyFrame& body, int64_t v, GarmentKind kind);
// The same at region vertex v, following its boundary snap.
PatternCoords pattern_coords(const BodyFrame& body, const GarmentRegion& region, int64_t v);

// Topological clean-up of a face set on the refined body: drops small islands, fills small holes,
// smooths the boundary (faces hanging by one edge) and removes pinches (vertices whose faces in
// the set form several fans), so that the set is a manifold surface with boundary.
void clean_region(const BodyFrame& body, std::vector<std::uint8_t>& face_in);

// Marks the vertices of the faces in `face_in`.
std::vector<std::uint8_t> region_vertices(const BodyFrame& body,
                                          const std::vector<std::uint8_t>& face_in);

}  // namespace dama::synth
