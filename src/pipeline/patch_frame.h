// Per-patch preparation shared by inference (run.cpp) and training-sample generation
// (training.cpp): the boundary condition, the local frame, the boundary tokens, the point
// clouds and their packing, and the decoding and gluing of a patch's tokens. One implementation,
// so training data is tokenized and packed exactly as the model sees it at inference.
// Internal to src/pipeline.
#pragma once

#include <algorithm>
#include <cstdint>
#include <vector>

#include "meshmosaic/core/random.h"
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
enum SeedStream : uint64_t { seed_global_points = 1, seed_local_points = 2, seed_sampling = 3 };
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
      packed[6 * i + a] = static_cast<float>(static_cast<_Float16>(p[order[a]]));
      packed[6 * i + 3 + a] = static_cast<float>(static_cast<_Float16>(samples.normals[i][order[a]]));
    }
  }
  return packed;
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
// boundary tokens (4.4). `generated` holds the faces made so far, in the shape frame.
inline PatchFrame prepare_patch_frame(const Mesh& generated, const Mesh& input, const std::vector<int32_t>& patch_faces,
                                      const BoundaryOptions& options) {
  PatchFrame pf;
  pf.boundary = select_boundary_faces(generated, input, patch_faces, options);
  BoundingBox box = bounding_box(input, patch_faces);
  if (!pf.boundary.empty()) {
    const BoundingBox b = bounding_box(generated, pf.boundary);
    box.min = box.min.cwiseMin(b.min);
    box.max = box.max.cwiseMax(b.max);
  }
  pf.to_local = normalization_transform(box, 0.95);
  pf.patch_local = extract_faces(input, patch_faces, &pf.to_local);
  if (!pf.boundary.empty()) {
    pf.boundary_local = extract_faces(generated, pf.boundary, &pf.to_local);
    auto tokens = tokenize(pf.boundary_local, TokenizeMode::in_frame);
    if (tokens.ok()) pf.boundary_tokens = std::move(tokens->serialization.tokens);
  }
  return pf;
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
  for (size_t f = 0; f < assembler.face_patch().size(); ++f)
    if (std::binary_search(patch.touching.begin(), patch.touching.end(), assembler.face_patch()[f]))
      seam_faces.push_back(static_cast<int32_t>(f));
  const double grid_extent = 2.0 / vocab::quant_levels;  // one cell of [-1, 1] at 512 levels
  return assembler.add_patch(generated, id, seam_faces, grid_extent / to_local.scale, displacement);
}

}  // namespace mm::patch_frame
