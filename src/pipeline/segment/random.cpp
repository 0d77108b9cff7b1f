// `--segment random`: the training-time scheme. N_seg = round(N_f / patch_faces × U[0.5, 2.5])
// farthest-point seeds, every face to its nearest seed (Voronoi cells); a cell's fragments that
// are not edge-connected to its main piece join a neighbouring cell.
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

#include "meshmosaic/core/random.h"
#include "shared.h"

namespace mm::segment_modes {

namespace {

// Fragments move all at once, so one may join a piece that moves away itself: a few rounds settle it.
constexpr int kFragmentRounds = 8;

// Every fragment (a piece of a cell other than its largest) joins the neighbouring cell it
// shares the most edge length with. Returns whether any face moved.
bool join_fragments(const FaceGraph& g, std::vector<int32_t>& labels) {
  const size_t n = labels.size();
  int32_t n_pieces = 0;
  const std::vector<int32_t> piece = label_pieces(g, labels, &n_pieces);
  std::vector<int64_t> piece_size(n_pieces, 0);
  for (int32_t p : piece) ++piece_size[p];
  std::map<int32_t, int32_t> main_piece;  // label -> its largest piece
  for (size_t f = 0; f < n; ++f) {
    auto [it, inserted] = main_piece.try_emplace(labels[f], piece[f]);
    if (piece_size[piece[f]] > piece_size[it->second]) it->second = piece[f];
  }
  std::vector<std::map<int32_t, double>> shared(n_pieces);  // fragment -> neighbour label -> edge length
  for (size_t f = 0; f < n; ++f) {
    if (main_piece[labels[f]] == piece[f]) continue;
    for (int32_t k = g.offsets[f]; k < g.offsets[f + 1]; ++k) {
      const int32_t h = g.links[k].face;
      if (labels[h] != labels[f]) shared[piece[f]][labels[h]] += g.links[k].edge_length;
    }
  }
  bool changed = false;
  std::vector<int32_t> joined = labels;
  for (size_t f = 0; f < n; ++f) {
    const auto& candidates = shared[piece[f]];
    if (candidates.empty()) continue;
    int32_t best = candidates.begin()->first;
    for (const auto& [l, length] : candidates)
      if (length > candidates.at(best)) best = l;
    joined[f] = best;
    changed = true;
  }
  labels = std::move(joined);
  return changed;
}

}  // namespace

std::vector<int32_t> random_labels(const FaceGraph& g, const SegmentOptions& options) {
  const size_t n = g.n_faces();
  Rng rng(options.seed, 0x5e9);
  const double scale = 0.5 + 2.0 * rng.uniform();
  const size_t k = std::max<size_t>(1, static_cast<size_t>(std::lround(static_cast<double>(n) / options.patch_faces * scale)));
  std::vector<int32_t> all(n);
  for (size_t f = 0; f < n; ++f) all[f] = static_cast<int32_t>(f);
  const std::vector<int32_t> seeds = farthest_faces(g, all, static_cast<int32_t>(rng.below(n)), k);
  std::vector<int32_t> labels(n, 0);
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
  for (int round = 0; round < kFragmentRounds; ++round)
    if (!join_fragments(g, labels)) break;
  // Fragments left after the last round become patches of their own: patches are edge-connected.
  return label_pieces(g, labels);
}

}  // namespace mm::segment_modes
