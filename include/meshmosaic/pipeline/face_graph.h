// The dual graph of a triangle mesh: faces are nodes, faces sharing an edge are neighbours; for a
// point cloud, the graph of nearest neighbours. Used by segmentation and patch ordering.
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

// The graph of a point cloud's surface elements (mesh/point_cloud.h, one face per point): each
// face is linked to the faces of its `k` nearest points, both ways; a link's length is half the
// points' distance (what a shared edge of faces that size would be), its dihedral and concavity
// come from the points' normals as a mesh's come from its faces'.
FaceGraph build_point_graph(const Mesh& elements, const std::vector<Vec3>& normals, int k = 8);

}  // namespace mm
