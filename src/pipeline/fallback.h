// The fallback pass of `--fallback decimate` (docs/pipeline.md, "Fit and fallback"): the output
// assembled again with the poor patches replaced by their input faces, decimated with their border
// locked, and on a closed input with every seam closed. Internal to src/pipeline.
#pragma once

#include <cstdint>
#include <vector>

#include "meshmosaic/mesh/mesh.h"
#include "meshmosaic/mesh/preprocess.h"
#include "meshmosaic/pipeline/order.h"

namespace mm::fallback {

// A patch as generated, in the order it was assembled.
struct GeneratedPiece {
  int32_t id = 0;
  Mesh mesh;                     // the chosen candidate, shape frame, before the glue translation
  Vec3 displacement = Vec3::Zero();
  SimilarityTransform to_local;  // the patch's local frame (its grid's cell size)
  bool poor = false;
};

struct FallbackAssembly {
  Mesh mesh;                        // shape frame, faces of the generated pieces first
  std::vector<int32_t> face_patch;  // (n_faces); a strip's faces: the patch of its fallback side
  std::vector<uint8_t> fell_back;   // (n_pieces)
  size_t zipped_seams = 0;
};

// Replaces the poor pieces by their input faces (`shape`'s faces of patches[id]) decimated to the
// faces per input face the pieces that fit have (the median), with the patch border locked, so
// fallback patches glue to each other exactly. On a closed input, each boundary loop between the
// generated and the fallback faces is closed with a strip (zip_loops); a patch still next to an
// open or non-manifold edge falls back too and the whole is assembled again, at most a few
// rounds, after which every patch falls back (a closed 2-manifold input then gives a closed
// output). Deterministic.
FallbackAssembly assemble_with_fallback(const Mesh& shape, const std::vector<PatchInfo>& patches,
                                        const std::vector<GeneratedPiece>& pieces, double index_cell,
                                        bool input_closed);

}  // namespace mm::fallback
