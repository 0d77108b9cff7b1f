// `--segment components`: one patch per edge-connected component; tiny ones join the nearest.
#include "shared.h"

namespace mm::segment_modes {

std::vector<int32_t> component_labels(const FaceGraph& g, int min_faces) {
  std::vector<int32_t> labels = edge_components(g);
  merge_tiny_components(g, labels, min_faces);
  return labels;
}

}  // namespace mm::segment_modes
