// Patch order: breadth-first over patch adjacency from the lowest patch, so every patch but a
// component's first touches an already generated one (spec/meshmosaic.md section 2, step 3).
#pragma once

#include <cstdint>
#include <vector>

#include "meshmosaic/mesh/mesh.h"
#include "meshmosaic/pipeline/face_graph.h"

namespace mm {

struct PatchInfo {
  std::vector<int32_t> faces;       // input faces of the patch, ascending
  Vec3 centroid = Vec3::Zero();     // area-weighted centroid of those faces
  std::vector<int32_t> neighbours;  // patches sharing an edge with this one, ascending
  std::vector<int32_t> touching;    // patches sharing a vertex with this one (seams), ascending
};

// Faces, centroids and adjacency of every patch (labels 0..n_patches-1).
// `graph`: the graph the labels were made on when it is not the mesh's dual graph (face_graph.h).
std::vector<PatchInfo> describe_patches(const Mesh& mesh, const std::vector<int32_t>& labels, int32_t n_patches,
                                        const FaceGraph* graph = nullptr);

// BFS order. `up_axis` 0, 1 or 2: "lowest" compares the centroid on the up axis first, then on the
// remaining axes in x, y, z order (the rule segmentation starts its splits from too). Neighbours
// are queued lowest first; when the queue empties, the next component starts at the lowest
// unvisited patch.
std::vector<int32_t> bfs_patch_order(const std::vector<PatchInfo>& patches, int up_axis);

}  // namespace mm
