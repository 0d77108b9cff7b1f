#include "meshmosaic/pipeline/segment.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <queue>

#include "meshmosaic/core/random.h"
#include "meshmosaic/mesh/preprocess.h"
#include "meshmosaic/pipeline/face_graph.h"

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

// Crossing a crease is made expensive, so grown regions meet along sharp and concave edges.
constexpr double kCreaseWeight = 20.0;
constexpr double kConcaveFactor = 2.0;
constexpr int kLloydIterations = 3;
// Edges bent by more than this (between face normals) bound the first-stage regions.
constexpr double kSharpAngleDegrees = 40.0;

double link_cost(const FaceGraph& g, int32_t f, const FaceLink& link) {
  const double distance = (g.centroids[f] - g.centroids[link.face]).norm();
  const double bend = std::max(0.0, 1.0 - static_cast<double>(link.cos_dihedral));
  return distance * (1.0 + kCreaseWeight * bend * (link.concave ? kConcaveFactor : 1.0));
}

bool lower_point(const Vec3& a, const Vec3& b) {
  if (a[1] != b[1]) return a[1] < b[1];
  if (a[0] != b[0]) return a[0] < b[0];
  return a[2] < b[2];
}

// Edge-connected pieces of each label. piece[f] numbers pieces in order of lowest face.
int32_t label_pieces(const FaceGraph& g, const std::vector<int32_t>& labels, std::vector<int32_t>& piece) {
  const size_t n = g.n_faces();
  piece.assign(n, -1);
  int32_t count = 0;
  std::vector<int32_t> stack;
  for (size_t start = 0; start < n; ++start) {
    if (piece[start] >= 0) continue;
    piece[start] = count;
    stack.assign(1, static_cast<int32_t>(start));
    while (!stack.empty()) {
      const int32_t f = stack.back();
      stack.pop_back();
      for (int32_t k = g.offsets[f]; k < g.offsets[f + 1]; ++k) {
        const int32_t h = g.links[k].face;
        if (piece[h] < 0 && labels[h] == labels[f]) {
          piece[h] = count;
          stack.push_back(h);
        }
      }
    }
    ++count;
  }
  return count;
}

// Flood fill over links flatter than the sharp angle; regions numbered by lowest face.
std::vector<int32_t> crease_regions(const FaceGraph& g) {
  const double cos_sharp = std::cos(kSharpAngleDegrees * M_PI / 180.0);
  std::vector<int32_t> labels(g.n_faces(), -1);
  int32_t count = 0;
  std::vector<int32_t> stack;
  for (size_t start = 0; start < g.n_faces(); ++start) {
    if (labels[start] >= 0) continue;
    labels[start] = count;
    stack.assign(1, static_cast<int32_t>(start));
    while (!stack.empty()) {
      const int32_t f = stack.back();
      stack.pop_back();
      for (int32_t k = g.offsets[f]; k < g.offsets[f + 1]; ++k) {
        const FaceLink& link = g.links[k];
        if (labels[link.face] < 0 && link.cos_dihedral >= cos_sharp) {
          labels[link.face] = count;
          stack.push_back(link.face);
        }
      }
    }
    ++count;
  }
  return labels;
}

// Farthest point sampling over face centroids of `faces`; the first seed is `first`.
std::vector<int32_t> farthest_faces(const FaceGraph& g, const std::vector<int32_t>& faces, int32_t first, size_t k) {
  std::vector<int32_t> seeds = {first};
  std::vector<double> nearest(faces.size(), std::numeric_limits<double>::infinity());
  while (seeds.size() < std::min(k, faces.size())) {
    const Vec3& last = g.centroids[seeds.back()];
    size_t best = 0;
    double best_distance = -1;
    for (size_t i = 0; i < faces.size(); ++i) {
      nearest[i] = std::min(nearest[i], (g.centroids[faces[i]] - last).squaredNorm());
      if (nearest[i] > best_distance) {
        best_distance = nearest[i];
        best = i;
      }
    }
    if (best_distance <= 0) break;  // all remaining faces coincide with a seed
    seeds.push_back(faces[best]);
  }
  return seeds;
}

// Multi-source Dijkstra on the faces whose `region` equals `region_id`, with crease-weighted
// costs. Writes labels first_label + seed index. Every face of the region is reached (regions
// are edge-connected), and each grown region is connected (its shortest-path tree).
void grow_regions(const FaceGraph& g, const std::vector<int32_t>& region, int32_t region_id,
                  const std::vector<int32_t>& faces, const std::vector<int32_t>& seeds, int32_t first_label,
                  std::vector<double>& distance, std::vector<int32_t>& labels) {
  using Item = std::pair<double, int32_t>;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> queue;
  for (int32_t f : faces) distance[f] = std::numeric_limits<double>::infinity();
  for (size_t s = 0; s < seeds.size(); ++s) {
    distance[seeds[s]] = 0.0;
    labels[seeds[s]] = first_label + static_cast<int32_t>(s);
    queue.push({0.0, seeds[s]});
  }
  while (!queue.empty()) {
    const auto [d, f] = queue.top();
    queue.pop();
    if (d > distance[f]) continue;
    for (int32_t k = g.offsets[f]; k < g.offsets[f + 1]; ++k) {
      const FaceLink& link = g.links[k];
      if (region[link.face] != region_id) continue;
      const double nd = d + link_cost(g, f, link);
      if (nd < distance[link.face]) {
        distance[link.face] = nd;
        labels[link.face] = labels[f];
        queue.push({nd, link.face});
      }
    }
  }
}

// Splits the faces of `region_id` into k crease-aware regions (FPS seeds, Dijkstra growth, a few
// Lloyd steps). Returns the labels used.
std::vector<int32_t> split_region(const FaceGraph& g, const std::vector<int32_t>& region, int32_t region_id,
                                  const std::vector<int32_t>& faces, size_t k, int32_t& next_label,
                                  std::vector<double>& distance, std::vector<int32_t>& labels) {
  int32_t lowest = faces[0];
  for (int32_t f : faces)
    if (lower_point(g.centroids[f], g.centroids[lowest])) lowest = f;
  std::vector<int32_t> seeds = farthest_faces(g, faces, lowest, k);
  const int32_t first_label = next_label;
  for (int iteration = 0; iteration <= kLloydIterations; ++iteration) {
    grow_regions(g, region, region_id, faces, seeds, first_label, distance, labels);
    if (iteration == kLloydIterations) break;
    // Move each seed to the face nearest its region's area-weighted centroid.
    std::vector<Vec3> sum(seeds.size(), Vec3::Zero());
    std::vector<double> area(seeds.size(), 0.0);
    for (int32_t f : faces) {
      const int32_t s = labels[f] - first_label;
      sum[s] += g.areas[f] * g.centroids[f];
      area[s] += g.areas[f];
    }
    std::vector<double> best(seeds.size(), std::numeric_limits<double>::infinity());
    std::vector<int32_t> moved = seeds;
    for (int32_t f : faces) {
      const int32_t s = labels[f] - first_label;
      if (area[s] <= 0) continue;
      const double d = (g.centroids[f] - sum[s] / area[s]).squaredNorm();
      if (d < best[s]) {
        best[s] = d;
        moved[s] = f;
      }
    }
    if (moved == seeds) break;
    seeds = moved;
  }
  next_label += static_cast<int32_t>(seeds.size());
  std::vector<int32_t> used(seeds.size());
  for (size_t s = 0; s < seeds.size(); ++s) used[s] = first_label + static_cast<int32_t>(s);
  return used;
}

// Merges labels smaller than min_faces into the adjacent label sharing the longest edge, preferring
// neighbours that stay within max_faces. Labels without neighbours stay as they are.
void merge_slivers(const FaceGraph& g, std::vector<int32_t>& labels, int min_faces, int max_faces) {
  for (bool merged_any = true; merged_any;) {
    merged_any = false;
    std::map<int32_t, int64_t> size;
    for (int32_t l : labels) ++size[l];
    std::map<int32_t, std::map<int32_t, double>> shared;  // label -> neighbour label -> edge length
    for (size_t f = 0; f < labels.size(); ++f) {
      if (size[labels[f]] >= min_faces) continue;
      for (int32_t k = g.offsets[f]; k < g.offsets[f + 1]; ++k) {
        const int32_t other = labels[g.links[k].face];
        if (other != labels[f]) shared[labels[f]][other] += g.links[k].edge_length;
      }
    }
    // Smallest slivers first; a label changed in this round is not touched again until the next.
    std::vector<std::pair<int64_t, int32_t>> slivers;
    for (const auto& [l, neighbours] : shared) slivers.push_back({size[l], l});
    std::sort(slivers.begin(), slivers.end());
    std::map<int32_t, int32_t> merged_into;
    std::map<int32_t, bool> touched;
    for (const auto& [sliver_size, sliver] : slivers) {
      if (touched[sliver]) continue;
      int32_t target = -1;
      bool target_fits = false;
      double target_shared = -1;
      for (const auto& [l, length] : shared[sliver]) {
        if (touched[l]) continue;
        const bool fits = size[l] + sliver_size <= max_faces;
        if ((fits && !target_fits) || (fits == target_fits && length > target_shared)) {
          target = l;
          target_fits = fits;
          target_shared = length;
        }
      }
      if (target < 0) continue;
      merged_into[sliver] = target;
      touched[sliver] = touched[target] = true;
      merged_any = true;
    }
    for (int32_t& l : labels) {
      auto it = merged_into.find(l);
      if (it != merged_into.end()) l = it->second;
    }
  }
}

// Components smaller than min_faces join the patch whose face centroid is nearest.
void merge_tiny_components(const Mesh& mesh, const FaceGraph& g, std::vector<int32_t>& labels, int min_faces) {
  int32_t n_components = 0;
  const std::vector<int32_t> component = connected_components(mesh, Connectivity::edge, &n_components);
  std::vector<int64_t> size(n_components, 0);
  for (int32_t c : component) ++size[c];
  std::vector<char> tiny(n_components, 0);
  bool any_big = false;
  for (int32_t c = 0; c < n_components; ++c) {
    tiny[c] = size[c] < min_faces;
    any_big |= !tiny[c];
  }
  if (!any_big) return;
  for (int32_t c = 0; c < n_components; ++c) {
    if (!tiny[c]) continue;
    int32_t anchor = -1;
    for (size_t f = 0; f < labels.size(); ++f)
      if (component[f] == c) {
        anchor = static_cast<int32_t>(f);
        break;
      }
    double best = std::numeric_limits<double>::infinity();
    int32_t best_label = labels[anchor];
    for (size_t f = 0; f < labels.size(); ++f) {
      if (tiny[component[f]]) continue;
      const double d = (g.centroids[f] - g.centroids[anchor]).squaredNorm();
      if (d < best) {
        best = d;
        best_label = labels[f];
      }
    }
    for (size_t f = 0; f < labels.size(); ++f)
      if (component[f] == c) labels[f] = best_label;
  }
}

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

Result<std::vector<int32_t>> read_face_labels(const std::string& path, size_t n_faces) {
  std::vector<int32_t> labels;
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return input_error(path + ": no such labels file");
  std::ifstream in(path);
  if (!in) return input_error(path + ": cannot open labels file");
  std::string line;
  size_t line_number = 0;
  while (std::getline(in, line)) {
    ++line_number;
    const size_t first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos) continue;
    const size_t last = line.find_last_not_of(" \t\r");
    const std::string word = line.substr(first, last - first + 1);
    size_t used = 0;
    long value = -1;
    try {
      value = std::stol(word, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != word.size() || value < 0 || value > INT32_MAX)
      return input_error(path + ": line " + std::to_string(line_number) + ": '" + word +
                         "' is not a non-negative integer label");
    if (labels.size() >= n_faces)
      return input_error(path + ": more labels than the mesh's " + std::to_string(n_faces) + " faces");
    labels.push_back(static_cast<int32_t>(value));
  }
  if (labels.size() != n_faces)
    return input_error(path + ": " + std::to_string(labels.size()) + " labels for a mesh of " +
                       std::to_string(n_faces) + " faces");
  return labels;
}

int32_t split_disconnected_labels(const Mesh& mesh, std::vector<int32_t>& labels) {
  const FaceGraph g = build_face_graph(mesh);
  std::vector<int32_t> piece;
  const int32_t n = label_pieces(g, labels, piece);
  labels = piece;
  return n;
}

Result<Segmentation> segment_mesh(const Mesh& mesh, const SegmentOptions& options) {
  if (options.patch_faces < 1) return usage_error("--patch-faces must be at least 1");
  const size_t n = mesh.faces.size();
  const int min_faces = options.min_patch_faces > 0 ? options.min_patch_faces : std::max(8, options.patch_faces / 20);
  Segmentation result;
  result.labels.assign(n, 0);
  std::vector<int32_t>& labels = result.labels;
  const FaceGraph g = build_face_graph(mesh);

  switch (options.mode) {
    case SegmentMode::none:
      break;
    case SegmentMode::labels: {
      MM_ASSIGN_OR_RETURN(labels, read_face_labels(options.labels_path, n));
      break;
    }
    case SegmentMode::components:
      labels = connected_components(mesh, Connectivity::edge);
      merge_tiny_components(mesh, g, labels, min_faces);
      break;
    case SegmentMode::random: {
      // The training-time scheme: N_seg = N_f / patch_faces * U[0.5, 2.5] FPS seeds, Voronoi cells.
      Rng rng(options.seed, 0x5e9);
      const double scale = 0.5 + 2.0 * rng.uniform();
      const size_t k = std::max<size_t>(1, static_cast<size_t>(std::lround(static_cast<double>(n) / options.patch_faces * scale)));
      std::vector<int32_t> all(n);
      for (size_t f = 0; f < n; ++f) all[f] = static_cast<int32_t>(f);
      const std::vector<int32_t> seeds = farthest_faces(g, all, static_cast<int32_t>(rng.below(n)), k);
      for (size_t f = 0; f < n; ++f) {
        double best = std::numeric_limits<double>::infinity();
        for (size_t s = 0; s < seeds.size(); ++s) {
          const double d = (g.centroids[f] - g.centroids[seeds[s]]).squaredNorm();
          if (d < best) {
            best = d;
            labels[f] = static_cast<int32_t>(s);
          }
        }
      }
      // Disconnected fragments of a cell join the neighbouring cell they share most edge with.
      for (int round = 0; round < 8; ++round) {
        std::vector<int32_t> piece;
        const int32_t n_pieces = label_pieces(g, labels, piece);
        std::vector<int64_t> piece_size(n_pieces, 0);
        for (int32_t p : piece) ++piece_size[p];
        std::map<int32_t, int32_t> main_piece;  // label -> its largest piece
        for (size_t f = 0; f < n; ++f) {
          auto [it, inserted] = main_piece.try_emplace(labels[f], piece[f]);
          if (piece_size[piece[f]] > piece_size[it->second]) it->second = piece[f];
        }
        bool changed = false;
        std::vector<int32_t> new_labels = labels;
        std::vector<std::map<int32_t, double>> shared(n_pieces);
        for (size_t f = 0; f < n; ++f) {
          if (main_piece[labels[f]] == piece[f]) continue;
          for (int32_t e = g.offsets[f]; e < g.offsets[f + 1]; ++e) {
            const int32_t h = g.links[e].face;
            if (labels[h] != labels[f]) shared[piece[f]][labels[h]] += g.links[e].edge_length;
          }
        }
        for (size_t f = 0; f < n; ++f) {
          const auto& candidates = shared[piece[f]];
          if (candidates.empty()) continue;
          int32_t best = candidates.begin()->first;
          for (const auto& [l, length] : candidates)
            if (length > candidates.at(best)) best = l;
          new_labels[f] = best;
          changed = true;
        }
        labels = new_labels;
        if (!changed) break;
      }
      break;
    }
    case SegmentMode::automatic: {
      // Regions bounded by creases first (flood fill that does not cross a sharp edge), slivers
      // merged; then regions above the bound are split by crease-weighted growth.
      labels = crease_regions(g);
      merge_slivers(g, labels, min_faces, options.patch_faces);
      int32_t next_label = *std::max_element(labels.begin(), labels.end()) + 1;
      std::vector<double> distance(n);
      // Split every region above the bound, until none is left.
      for (bool split_any = true; split_any;) {
        split_any = false;
        std::map<int32_t, std::vector<int32_t>> members;
        for (size_t f = 0; f < n; ++f) members[labels[f]].push_back(static_cast<int32_t>(f));
        const std::vector<int32_t> region = labels;
        for (const auto& [l, faces] : members) {
          if (static_cast<int64_t>(faces.size()) <= options.patch_faces) continue;
          const size_t k = std::max<size_t>(2, static_cast<size_t>(std::ceil(faces.size() / (0.7 * options.patch_faces))));
          split_region(g, region, l, faces, k, next_label, distance, labels);
          split_any = true;
        }
      }
      merge_slivers(g, labels, min_faces, options.patch_faces);
      merge_tiny_components(mesh, g, labels, min_faces);
      break;
    }
  }
  if (options.mode == SegmentMode::labels || options.mode == SegmentMode::random) {
    // Patches must be edge-connected: outside labels may not be.
    std::vector<int32_t> piece;
    label_pieces(g, labels, piece);
    labels = piece;
  }
  result.n_patches = compact_labels(labels);
  return result;
}

}  // namespace mm
