// What the segmentation modes share: the one flood fill over the face graph, farthest-point
// seeds, the merge of tiny components, and the entry point of each mode (one file per mode;
// segment.cpp dispatches and renumbers). Internal to src/pipeline.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "meshmosaic/core/status.h"
#include "meshmosaic/pipeline/face_graph.h"
#include "meshmosaic/pipeline/segment.h"

namespace mm::segment_modes {

// Pieces of the face graph that stay together across every link where `joined(f, link)` holds
// (the relation must be symmetric). piece[f] is 0..n-1 in order of each piece's lowest face.
template <class Joined>
std::vector<int32_t> flood_fill(const FaceGraph& g, Joined joined, int32_t* n_pieces = nullptr) {
  std::vector<int32_t> piece(g.n_faces(), -1);
  int32_t count = 0;
  std::vector<int32_t> stack;
  for (size_t start = 0; start < g.n_faces(); ++start) {
    if (piece[start] >= 0) continue;
    piece[start] = count;
    stack.assign(1, static_cast<int32_t>(start));
    while (!stack.empty()) {
      const int32_t f = stack.back();
      stack.pop_back();
      for (int32_t k = g.offsets[f]; k < g.offsets[f + 1]; ++k) {
        const FaceLink& link = g.links[k];
        if (piece[link.face] < 0 && joined(f, link)) {
          piece[link.face] = count;
          stack.push_back(link.face);
        }
      }
    }
    ++count;
  }
  if (n_pieces) *n_pieces = count;
  return piece;
}

// Edge-connected components, numbered as flood_fill numbers them.
inline std::vector<int32_t> edge_components(const FaceGraph& g, int32_t* n_components = nullptr) {
  return flood_fill(g, [](int32_t, const FaceLink&) { return true; }, n_components);
}

// Edge-connected pieces of each label, numbered as flood_fill numbers them.
inline std::vector<int32_t> label_pieces(const FaceGraph& g, const std::vector<int32_t>& labels,
                                         int32_t* n_pieces = nullptr) {
  return flood_fill(g, [&](int32_t f, const FaceLink& link) { return labels[link.face] == labels[f]; }, n_pieces);
}

// Farthest point sampling over the centroids of `faces`, starting at `first`; at most k seeds.
std::vector<int32_t> farthest_faces(const FaceGraph& g, const std::vector<int32_t>& faces, int32_t first, size_t k);

// Edge-connected components below min_faces join the patch whose face centroid is nearest
// (unless every component is that small).
void merge_tiny_components(const FaceGraph& g, std::vector<int32_t>& labels, int min_faces);

// The modes. Labels need not be compact: segment_mesh renumbers them.
std::vector<int32_t> automatic_labels(const FaceGraph& g, const SegmentOptions& options, int min_faces);
std::vector<int32_t> random_labels(const FaceGraph& g, const SegmentOptions& options);
std::vector<int32_t> component_labels(const FaceGraph& g, int min_faces);
// The labels file at `path`, one label per input face (n_input_faces of them), carried to the
// graph's faces (face k is input face input_face[k]) and split into edge-connected pieces.
Result<std::vector<int32_t>> file_labels(const FaceGraph& g, const std::string& path,
                                         const std::vector<int32_t>& input_face, size_t n_input_faces);

}  // namespace mm::segment_modes
