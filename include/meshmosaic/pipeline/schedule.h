// Which patches can be generated together (docs/pipeline.md, "Patches in parallel"): a patch's
// parents are the earlier patches of the BFS order with an input face within the boundary margin
// of its input faces; its boundary condition is taken from their generated faces only, so it can
// be generated as soon as they are assembled. Its wave is 1 + the deepest wave of its parents
// (0 without parents); the patches of a wave do not depend on each other.
#pragma once

#include <cstdint>
#include <vector>

#include "meshmosaic/mesh/mesh.h"
#include "meshmosaic/pipeline/order.h"

namespace mm {

struct PatchSchedule {
  std::vector<std::vector<int32_t>> parents;  // (n_patches): each patch's parents, ascending ids
  std::vector<int32_t> wave;                  // (n_patches): -1 for a patch not in the order
  std::vector<std::vector<int32_t>> waves;    // patch ids of each wave, in the order's sequence

  // The waves one after the other: the sequence in which patches are assembled.
  std::vector<int32_t> sequence() const;
};

// `margin`: absolute, in the frame of `input` (BoundaryOptions::margin). Patches that share a
// vertex with an earlier one always have it as a parent.
PatchSchedule schedule_patches(const Mesh& input, const std::vector<PatchInfo>& patches,
                               const std::vector<int32_t>& order, double margin);

}  // namespace mm
