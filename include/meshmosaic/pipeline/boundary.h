// Boundary condition of a patch: the already generated faces nearest to it
// (spec/meshmosaic.md section 2, step 4.1).
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include "meshmosaic/mesh/mesh.h"

namespace mm {

struct BoundaryOptions {
  int max_faces = 512;
  double margin = 0.0;  // absolute distance, in the frame of both meshes
};

// Faces of `generated` within `margin` of the patch's input faces (`input` faces `patch_faces`),
// nearest first (ties by face index), at most max_faces. A face's distance is the smallest
// distance of its centroid and its three corners to the patch surface.
// `distances`, when given, receives the distance of each chosen face.
std::vector<int32_t> select_boundary_faces(const Mesh& generated, const Mesh& input,
                                           const std::vector<int32_t>& patch_faces,
                                           const BoundaryOptions& options, std::vector<double>* distances = nullptr);

// The same selection over an index of generated faces: `nearby(box)` gives the faces whose
// centroid lies in `box` (as a mesh, with each face's id), `max_face_reach` bounds the distance
// from any generated face's centroid to its corners. Small boxes first: once the max_faces nearest
// in a box are nearer than its border by more than max_face_reach, no face outside can beat
// them, so the cost follows the faces near the patch, not the margin nor the whole mesh. The
// result is that of the function above on all generated faces.
struct NearbyFaces {
  Mesh mesh;
  std::vector<int32_t> ids;  // (mesh.faces.size()): the caller's name of each face
};
struct BoundarySelection {
  NearbyFaces nearby;
  std::vector<int32_t> chosen;  // indices into nearby, nearest first
};
BoundarySelection select_boundary_faces(const std::function<NearbyFaces(const BoundingBox&)>& nearby,
                                        double max_face_reach, const Mesh& input,
                                        const std::vector<int32_t>& patch_faces, const BoundaryOptions& options);

// Which of `groups` (another patch's faces of `input`, with their bounding box) has a face
// within `margin` of the patch's faces, a face's distance measured as above: indices into
// `groups`, ascending. A group whose box lies too far from the patch is not looked at; for the
// others the cost follows their faces near the patch.
struct FaceGroup {
  const std::vector<int32_t>* faces = nullptr;
  BoundingBox box;
};
std::vector<size_t> groups_within_margin(const Mesh& input, const std::vector<int32_t>& patch_faces,
                                         const std::vector<FaceGroup>& groups, double margin);

}  // namespace mm
