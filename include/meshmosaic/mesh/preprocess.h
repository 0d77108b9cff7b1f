// Mesh preprocessing shared by the pipeline, the tokenizer front end and the evaluation:
// normalisation with its inverse, cleaning, connectivity and seeded surface sampling.
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include "meshmosaic/core/status.h"
#include "meshmosaic/mesh/mesh.h"

namespace mm {

// p' = (p - center) * scale, and back.
struct SimilarityTransform {
  Vec3 center = Vec3::Zero();
  double scale = 1.0;

  Vec3 apply(const Vec3& p) const { return (p - center) * scale; }
  Vec3 invert(const Vec3& q) const { return q / scale + center; }
};

// Centre the bounding box and scale the longest side to [-half_extent, half_extent]
// (0.95 is the DeepMesh frame). A mesh of zero extent gets scale 1.
SimilarityTransform normalization_transform(const BoundingBox& box, double half_extent = 0.95);
void apply_transform(Mesh& mesh, const SimilarityTransform& transform);
void invert_transform(Mesh& mesh, const SimilarityTransform& transform);

struct EdgeStats {
  size_t boundary_edges = 0;      // edges with one incident face
  size_t non_manifold_edges = 0;  // edges with more than two incident faces
};
EdgeStats edge_stats(const Mesh& mesh);
// The boundary edges themselves, as (min, max) vertex pairs, ascending.
std::vector<std::pair<int32_t, int32_t>> open_edges(const Mesh& mesh);

struct CleanReport {
  size_t n_input_faces = 0;            // faces before cleaning
  std::vector<int32_t> input_face;     // (n_kept_faces): index among the input faces of each kept face
  size_t dropped_repeated_index = 0;   // faces with a vertex index twice
  size_t dropped_zero_area = 0;        // faces whose corners are collinear or coincident
  size_t dropped_unreferenced = 0;     // vertices no face uses
  EdgeStats edges;                     // of the cleaned mesh
};
// Drops faces with a repeated index or zero area and unreferenced vertices (order preserved).
// Whatever is attached to the input's faces follows them through `input_face`.
CleanReport clean_mesh(Mesh& mesh);

enum class Connectivity { edge, vertex };
// Label per face, 0..n-1, in order of each component's lowest face index.
std::vector<int32_t> connected_components(const Mesh& mesh, Connectivity connectivity,
                                          int32_t* n_components = nullptr);

struct SurfaceSamples {
  std::vector<Vec3> points;       // (n, 3)
  std::vector<Vec3> normals;      // (n, 3), unit face normal of the face the point lies on
  std::vector<int32_t> face_ids;  // (n)
};

// Area-weighted uniform samples with face normals. Sample i depends only on (seed, i), so results
// are identical for any thread count. Only faces in `face_ids` when given. Error when the total
// area is zero.
Result<SurfaceSamples> sample_surface(const Mesh& mesh, size_t n, uint64_t seed,
                                      const std::vector<int32_t>* face_ids = nullptr);

}  // namespace mm
