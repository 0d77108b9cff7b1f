// Per-patch preparation shared by inference (run.cpp) and training-sample generation
// (training.cpp): the boundary condition, the local frame, the boundary tokens, the point
// clouds and their packing, and the decoding and gluing of a patch's tokens. One implementation,
// so training data is tokenized and packed exactly as the model sees it at inference.
// Internal to src/pipeline.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "meshmosaic/core/random.h"
#include "meshmosaic/kernels/dtype.h"
#include "meshmosaic/mesh/mesh.h"
#include "meshmosaic/mesh/preprocess.h"
#include "meshmosaic/pipeline/assemble.h"
#include "meshmosaic/pipeline/boundary.h"
#include "meshmosaic/pipeline/order.h"
#include "meshmosaic/tokenizer/detokenizer.h"
#include "meshmosaic/tokenizer/quantize.h"
#include "meshmosaic/tokenizer/serializer.h"
#include "meshmosaic/tokenizer/vocab.h"

namespace mm::patch_frame {

// Independent seed streams per purpose and patch.
enum SeedStream : uint64_t {
  seed_global_points = 1,
  seed_local_points = 2,
  seed_sampling = 3,
  seed_candidates = 4,  // candidates after the first
  seed_fit = 5,         // a candidate's fit samples
};
inline uint64_t derive_seed(uint64_t seed, uint64_t stream, uint64_t patch, uint64_t attempt = 0) {
  return mix64(mix64(mix64(seed ^ (stream << 56)) ^ patch) ^ (attempt * 0x9e3779b97f4a7c15ULL));
}

// Faces `face_ids` of `mesh` as their own mesh (vertices compacted, order kept), mapped by `t`.
inline Mesh extract_faces(const Mesh& mesh, const std::vector<int32_t>& face_ids,
                          const SimilarityTransform* t = nullptr) {
  Mesh out;
  std::vector<int32_t> remap(mesh.vertices.size(), -1);
  out.faces.reserve(face_ids.size());
  for (int32_t f : face_ids) {
    Face face;
    for (int c = 0; c < 3; ++c) {
      int32_t& r = remap[mesh.faces[f][c]];
      if (r < 0) {
        r = static_cast<int32_t>(out.vertices.size());
        const Vec3& v = mesh.vertices[mesh.faces[f][c]];
        out.vertices.push_back(t ? t->apply(v) : v);
      }
      face[c] = r;
    }
    out.faces.push_back(face);
  }
  return out;
}

// DeepMesh's conditioning convention (spec B.1): columns permuted to (z, x, y) and the values
// rounded to float16, for points and normals alike.
inline std::vector<float> pack_points(const SurfaceSamples& samples, const SimilarityTransform& t) {
  std::vector<float> packed(samples.points.size() * 6);  // (n_points, 6)
  const int order[3] = {2, 0, 1};
  for (size_t i = 0; i < samples.points.size(); ++i) {
    const Vec3 p = t.apply(samples.points[i]);
    for (int a = 0; a < 3; ++a) {
      packed[6 * i + a] = round_to_f16(p[order[a]]);
      packed[6 * i + 3 + a] = round_to_f16(samples.normals[i][order[a]]);
    }
  }
  return packed;
}

// Cell of the spatial index over generated faces: half the extent of a typical patch (area per
// patch, as a square), so a boundary query visits a few cells whatever the size of the shape.
inline double boundary_index_cell(const Mesh& shape, int patch_faces) {
  double area = 0;
  for (size_t f = 0; f < shape.faces.size(); ++f) area += face_area(shape, f);
  const double per_patch = area * std::max(patch_faces, 1) / std::max<double>(double(shape.faces.size()), 1.0);
  return per_patch > 0 ? 0.5 * std::sqrt(per_patch) : 1.0;
}

// What a patch is conditioned on, before point sampling.
struct PatchFrame {
  std::vector<int32_t> boundary;     // faces of the already generated mesh, nearest first
  SimilarityTransform to_local;      // shape frame -> the patch's [-0.95, 0.95] frame
  Mesh patch_local;                  // the patch's input faces in the local frame
  Mesh boundary_local;               // the boundary faces in the local frame (empty: none)
  std::vector<Token> boundary_tokens;  // in-frame tokens of boundary_local, no BOS/EOS
};

// Boundary selection (step 4.1), local frame around the patch and its boundary (4.2) and the
// boundary tokens (4.4). `nearby` and `max_face_reach` are the generated faces, as
// select_boundary_faces takes them; pf.boundary holds their ids.
inline PatchFrame prepare_patch_frame(const std::function<NearbyFaces(const BoundingBox&)>& nearby, double max_face_reach,
                                      const Mesh& input, const std::vector<int32_t>& patch_faces,
                                      const BoundaryOptions& options) {
  PatchFrame pf;
  const BoundarySelection selection = select_boundary_faces(nearby, max_face_reach, input, patch_faces, options);
  const Mesh& generated = selection.nearby.mesh;
  const std::vector<int32_t>& chosen = selection.chosen;
  BoundingBox box = bounding_box(input, patch_faces);
  if (!chosen.empty()) {
    const BoundingBox b = bounding_box(generated, chosen);
    box.min = box.min.cwiseMin(b.min);
    box.max = box.max.cwiseMax(b.max);
  }
  pf.to_local = normalization_transform(box, 0.95);
  pf.patch_local = extract_faces(input, patch_faces, &pf.to_local);
  if (!chosen.empty()) {
    pf.boundary_local = extract_faces(generated, chosen, &pf.to_local);
    auto tokens = tokenize(pf.boundary_local, TokenizeMode::in_frame);
    if (tokens.ok()) pf.boundary_tokens = std::move(tokens->serialization.tokens);
  }
  pf.boundary.reserve(chosen.size());
  for (int32_t f : chosen) pf.boundary.push_back(selection.nearby.ids[f]);
  return pf;
}

// The same for a patch of an assembly in progress, its boundary taken from the assembled faces
// of its parents (`parents`: patch ids, ascending; schedule.h): only those near the patch are
// looked at.
inline PatchFrame prepare_patch_frame(const Assembler& assembler, const Mesh& input,
                                      const std::vector<int32_t>& patch_faces, const BoundaryOptions& options,
                                      const std::vector<int32_t>& parents) {
  const auto nearby = [&assembler, &parents](const BoundingBox& box) {
    NearbyFaces n;
    for (int32_t f : assembler.faces_with_centroid_in(box))
      if (std::binary_search(parents.begin(), parents.end(), assembler.face_patch()[f])) n.ids.push_back(f);
    n.mesh = assembler.extract_faces(n.ids);
    return n;
  };
  return prepare_patch_frame(nearby, assembler.max_face_reach(), input, patch_faces, options);
}

// Glue translation: how far the boundary moves when seen on this patch's grid, on average.
inline Vec3 glue_displacement(const PatchFrame& frame) {
  Vec3 displacement = Vec3::Zero();
  if (frame.boundary_local.vertices.empty()) return displacement;
  for (const Vec3& v : frame.boundary_local.vertices) {
    const Vec3 quantized = undiscretize(discretize(v));
    displacement += frame.to_local.invert(v) - frame.to_local.invert(quantized);
  }
  return displacement / static_cast<double>(frame.boundary_local.vertices.size());
}

// A patch's tokens -> its faces in the local frame. A broken tail loses only its incomplete fan;
// orientation is left to the assembler, which orients patches against their neighbours.
inline PostprocessedMesh decode_patch_tokens(const std::vector<Token>& tokens, bool stream_terminated, bool swap_xz) {
  DetokenizeOptions detokenize_options;
  detokenize_options.stream_terminated = stream_terminated;
  const Detokenized raw = detokenize(tokens, detokenize_options);
  const Mesh soup = raw.soup();
  Mesh complete;
  for (size_t f = 0; f < raw.n_faces(); ++f) {
    if (!raw.face_complete[f]) continue;
    const int32_t base = static_cast<int32_t>(complete.vertices.size());
    for (int c = 0; c < 3; ++c) complete.vertices.push_back(soup.vertices[soup.faces[f][c]]);
    complete.faces.push_back({base, base + 1, base + 2});
  }
  PostprocessOptions post;
  post.swap_xz = swap_xz;
  post.fix_orientation = false;
  return postprocess_decoded(complete, post);
}

// Adds a decoded patch (`generated`, already mapped back to the shape frame) to the assembly.
// Seams exist only with patches that share an input vertex with this one (an edge, or only a
// corner): all their faces are candidates, whatever the boundary condition selected.
inline AssembleReport assemble_patch(Assembler& assembler, const Mesh& generated, const PatchInfo& patch, int32_t id,
                                     const SimilarityTransform& to_local, const Vec3& displacement) {
  std::vector<int32_t> seam_faces;
  for (int32_t neighbour : patch.touching) {
    const std::vector<int32_t>& faces = assembler.faces_of_patch(neighbour);
    seam_faces.insert(seam_faces.end(), faces.begin(), faces.end());
  }
  std::sort(seam_faces.begin(), seam_faces.end());
  const double grid_extent = 2.0 / vocab::quant_levels;  // one cell of [-1, 1] at 512 levels
  return assembler.add_patch(generated, id, seam_faces, grid_extent / to_local.scale, displacement);
}

}  // namespace mm::patch_frame
