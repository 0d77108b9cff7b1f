// Parsing of --segment and the dispatch to the modes (one file each in segment/).
#include "meshmosaic/pipeline/segment.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <numeric>

#include "segment/shared.h"

namespace mm {

int patch_faces_for_window(int window) {
  return std::max(1, static_cast<int>(std::lround(2000.0 * window / 9000.0)));
}

Result<SegmentOptions> parse_segment_mode(const std::string& text) {
  SegmentOptions options;
  if (text == "auto") options.mode = SegmentMode::automatic;
  else if (text == "random") options.mode = SegmentMode::random;
  else if (text == "components") options.mode = SegmentMode::components;
  else if (text == "none") options.mode = SegmentMode::none;
  else if (text.rfind("labels:", 0) == 0 && text.size() > 7) {
    options.mode = SegmentMode::labels;
    options.labels_path = text.substr(7);
  } else {
    return usage_error("--segment: '" + text + "' is not one of auto, random, components, none, labels:FILE");
  }
  return options;
}

namespace {

// Renumbers labels 0..n-1 in order of each label's lowest face index.
int32_t compact_labels(std::vector<int32_t>& labels) {
  std::map<int32_t, int32_t> renumber;
  for (int32_t& l : labels) {
    auto [it, inserted] = renumber.try_emplace(l, static_cast<int32_t>(renumber.size()));
    l = it->second;
  }
  return static_cast<int32_t>(renumber.size());
}

}  // namespace

Result<Segmentation> segment_mesh(const Mesh& mesh, const SegmentOptions& options,
                                  const std::vector<int32_t>& input_face, size_t n_input_faces,
                                  const FaceGraph* graph) {
  if (options.patch_faces < 1) return usage_error("--patch-faces must be at least 1");
  if (options.up_axis < 0 || options.up_axis > 2) return usage_error("--up must be x, y or z");
  if (mesh.faces.empty()) return input_error("no faces to segment");
  if (input_face.size() != mesh.n_faces() ||
      std::any_of(input_face.begin(), input_face.end(),
                  [&](int32_t f) { return f < 0 || static_cast<size_t>(f) >= n_input_faces; }))
    return internal_error("segment_mesh: the face map does not fit the mesh and the input face count");
  const int min_faces = options.min_patch_faces > 0 ? options.min_patch_faces : std::max(8, options.patch_faces / 20);
  if (graph && graph->n_faces() != mesh.n_faces()) return internal_error("segment_mesh: the graph does not fit the mesh");
  const FaceGraph own = graph ? FaceGraph{} : build_face_graph(mesh);
  const FaceGraph& g = graph ? *graph : own;
  Segmentation result;
  switch (options.mode) {
    case SegmentMode::none:
      result.labels.assign(mesh.n_faces(), 0);
      break;
    case SegmentMode::automatic:
      result.labels = segment_modes::automatic_labels(g, options, min_faces);
      break;
    case SegmentMode::random:
      result.labels = segment_modes::random_labels(g, options);
      break;
    case SegmentMode::components:
      result.labels = segment_modes::component_labels(g, min_faces);
      break;
    case SegmentMode::labels: {
      MM_ASSIGN_OR_RETURN(result.labels, segment_modes::file_labels(g, options.labels_path, input_face, n_input_faces));
      break;
    }
  }
  result.n_patches = compact_labels(result.labels);
  return result;
}

Result<Segmentation> segment_mesh(const Mesh& mesh, const SegmentOptions& options) {
  std::vector<int32_t> identity(mesh.n_faces());
  std::iota(identity.begin(), identity.end(), 0);
  return segment_mesh(mesh, options, identity, identity.size());
}

int32_t split_disconnected_labels(const Mesh& mesh, std::vector<int32_t>& labels) {
  int32_t n_pieces = 0;
  labels = segment_modes::label_pieces(build_face_graph(mesh), labels, &n_pieces);
  return n_pieces;
}

}  // namespace mm
