// Assembly of generated patches into one half-edge mesh (OpenMesh), spec/meshmosaic.md section 2,
// step 4.8: merge generated vertices into the assembled boundary vertices they stand for, drop
// duplicate faces, keep would-be non-manifold faces by giving them their own vertices.
//
// Merge rule (docs/pipeline.md): every assembled vertex u carries a bound e(u) on how far it may
// lie from the input surface point it reproduces (half its patch's cell diagonal plus that patch's
// glue translation). A generated vertex g of a patch with cell size c (global units) stands for u
// when both lie on an open boundary and |g - u| <= c*sqrt(3)/2 + e(u); pairs are matched one to
// one, nearest first. This closes
// every seam of the oracle self-test whatever the two patches' scales.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "meshmosaic/mesh/mesh.h"
#include "meshmosaic/mesh/preprocess.h"

namespace mm {

struct AssembleReport {
  size_t added_faces = 0;
  size_t duplicate_faces = 0;     // already present (the model may re-emit boundary faces)
  size_t degenerate_faces = 0;    // two corners merged into one vertex
  size_t split_faces = 0;         // would have been non-manifold: added with duplicated vertices
  size_t merged_vertices = 0;     // generated vertices snapped onto assembled boundary vertices
  bool flipped = false;           // the patch's winding was reversed to match its neighbours
};

class Assembler {
 public:
  // `index_cell_size`: cell of the spatial index over the assembled faces' centroids, in global
  // units; about a patch's size keeps every boundary query local.
  explicit Assembler(double index_cell_size = 0.1);
  ~Assembler();
  Assembler(const Assembler&) = delete;
  Assembler& operator=(const Assembler&) = delete;

  // Adds an indexed patch, in the global frame before its glue translation. Its open-boundary
  // vertices matched to an open-boundary vertex of the assembled faces `seam_faces` merge into
  // it; all other vertices are added moved by `translation`. `cell_size`: one cell of the patch's 512^3 grid, in global units.
  AssembleReport add_patch(const Mesh& patch, int32_t patch_id, const std::vector<int32_t>& seam_faces,
                           double cell_size, const Vec3& translation);

  size_t n_faces() const;
  // The assembled mesh, faces in insertion order; face_patch()[f] is the patch of face f. No face
  // has a repeated corner and no two faces the same corners; faces of zero area are kept (a
  // sliver flattened by quantization still closes the surface). Vertices no face uses are left
  // out, the others keep their order.
  Mesh mesh() const;
  const std::vector<int32_t>& face_patch() const { return face_patch_; }

  // Assembled faces of one patch, ascending (empty for a patch not added).
  const std::vector<int32_t>& faces_of_patch(int32_t patch_id) const;
  // Largest distance from an assembled face's centroid to one of its corners.
  double max_face_reach() const;
  // Assembled faces whose centroid lies in `box`, ascending; the cost follows the faces near it.
  std::vector<int32_t> faces_with_centroid_in(const BoundingBox& box) const;
  // Faces `face_ids` as their own mesh, vertices in order of first use, mapped by `t`: the same
  // mesh as extracting them from mesh(), without building mesh().
  Mesh extract_faces(const std::vector<int32_t>& face_ids, const SimilarityTransform* t = nullptr) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::vector<int32_t> face_patch_;
};

}  // namespace mm
