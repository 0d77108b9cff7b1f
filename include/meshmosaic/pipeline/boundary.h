// Boundary condition of a patch: the already generated faces nearest to it
// (spec/meshmosaic.md section 2, step 4.1).
#pragma once

#include <cstdint>
#include <vector>

#include "meshmosaic/mesh/mesh.h"

namespace mm {

struct BoundaryOptions {
  int max_faces = 512;
  double margin = 0.0;  // absolute distance, in the frame of both meshes
};

// Faces of `generated` whose centroid lies within `margin` of the patch's input faces
// (`input` faces `patch_faces`), nearest first (ties by face index), at most max_faces.
std::vector<int32_t> select_boundary_faces(const Mesh& generated, const Mesh& input,
                                           const std::vector<int32_t>& patch_faces,
                                           const BoundaryOptions& options);

}  // namespace mm
