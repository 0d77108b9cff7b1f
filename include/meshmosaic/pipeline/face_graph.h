// The dual graph of a triangle mesh: faces are nodes, faces sharing an edge are neighbours.
// Used by segmentation and patch ordering.
#pragma once

#include <cstdint>
#include <vector>

#include "meshmosaic/mesh/mesh.h"

namespace mm {

struct FaceLink {
  int32_t face = 0;           // the neighbour
  float edge_length = 0.0f;   // length of the shared edge
  float cos_dihedral = 1.0f;  // dot of the two unit normals (1 = flat, -1 = folded back)
  bool concave = false;       // the neighbour bends towards this face's front side
};

struct FaceGraph {
  std::vector<int32_t> offsets;  // (n_faces + 1): links of face f are links[offsets[f] .. offsets[f+1])
  std::vector<FaceLink> links;   // (n_links)
  std::vector<Vec3> centroids;   // (n_faces, 3)
  std::vector<Vec3> normals;     // (n_faces, 3), unit (zero for degenerate faces)
  std::vector<double> areas;     // (n_faces)

  size_t n_faces() const { return centroids.size(); }
};

// Links are sorted by neighbour index, so the graph and everything built on it is deterministic.
FaceGraph build_face_graph(const Mesh& mesh);

}  // namespace mm
