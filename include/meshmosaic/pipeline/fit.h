// How well a generated patch fits the input faces it replaces: two-sided Chamfer distance, normal
// agreement and an F-score on seeded surface samples, plus the open edges the candidate leaves
// away from the patch's border (holes). `fit` sums these up in [0, 1] (1: every sample matched, no
// hole); the pipeline keeps the best-fitting candidate of a patch, calls a patch poor below its
// threshold (`--min-fit`) and scores the whole output against the input the same way.
//
//   const PatchFit fit = score_patch_fit(candidate, patch);  // both in the patch's local frame
//   if (better_fit(fit, best)) best = fit;
#pragma once

#include <cstddef>
#include <cstdint>

#include "meshmosaic/mesh/mesh.h"

namespace mm {

// Distances are absolute, in the local frame (longest side of the patch spans [-0.95, 0.95]; one
// cell of the model's 512-level grid over [-1, 1] is 2/512).
struct FitOptions {
  size_t samples = 4096;            // surface samples per mesh (0 counts as 1)
  uint64_t seed = 0;                // the same seed for both meshes: a mesh against itself scores 0
  double border_distance = 0.03;    // an open edge farther than this from the patch's border is a hole (about 8 cells)
  double open_edge_penalty = 0.002; // added to the score per such open edge (about half a cell)
  // A sample is matched when the other mesh has a sample within match_distance whose normal agrees
  // with its own up to sign within acos(match_min_dot) (60 degrees). 0.05 is about 13 cells and
  // 2.6 % of the frame; the samples themselves lie about 0.03 apart (4096 over a patch's area of
  // 2 to 4), so on the same surface a sample misses one only about once in a thousand.
  double match_distance = 0.05;
  double match_min_dot = 0.5;
};

struct PatchFit {
  double chamfer = 0;             // (candidate_to_patch + patch_to_candidate) / 2
  double candidate_to_patch = 0;  // mean NN distance of the candidate's samples to the patch's: spurious surface
  double patch_to_candidate = 0;  // mean NN distance of the patch's samples to the candidate's: missing surface
  double normal_agreement = 0;    // mean |n_a . n_b| over the NN pairs of both directions, in [0, 1]
  size_t open_edges = 0;          // edges of the candidate with one incident face
  size_t open_edges_inside = 0;   // those whose midpoint is farther than border_distance from the patch's border
  double score = 0;               // chamfer + open_edge_penalty * open_edges_inside; lower is better
  double precision = 0;           // fraction of the candidate's samples matched (see FitOptions)
  double recall = 0;              // fraction of the patch's samples matched
  double f1 = 0;                  // their harmonic mean, 0 when both are 0
  // f1 * (1 - open_edges_inside / (3 * candidate faces)): the share of the surface reproduced,
  // lowered by the share of the candidate's face sides that are holes. In [0, 1], higher is better.
  double fit = 0;
};

// Whether a fits better than b: the higher fit, and on a tie the lower score.
bool better_fit(const PatchFit& a, const PatchFit& b);

// The fit of `candidate` to `patch` (the patch's input faces), both in the same frame.
//
// Surfaces: options.samples area-weighted samples of each mesh (sample_surface, options.seed);
// nearest neighbours by k-d tree in both directions. A candidate or a patch with no face or zero
// total area cannot be sampled: chamfer, the two means and score are +infinity and
// normal_agreement, precision, recall, f1 and fit are 0 (the edge counts are still filled in).
//
// Open edges: an edge (unordered vertex pair, as in edge_stats) used by exactly one face of the
// candidate. The patch's border is its own such edges (seams with other patches and holes of the
// input). An open edge is inside when the distance from its midpoint to every border edge (as a
// segment, exactly up to rounding) is greater than border_distance; a patch without border edges
// (closed, or no faces) makes every open edge inside.
//
// Deterministic and bit-identical for any OpenMP thread count. Cost: O(F + samples log samples)
// for the surfaces and O(F log F) for the edges of both meshes (F faces), plus one ball query per
// open edge in a k-d tree over points along the border: the midpoints of equal pieces no longer
// than border_distance / 2 (at most 1024 pieces per edge, which bounds the memory by the
// patch's size; the ball grows with the longest piece, so the test stays exact). Faces must
// index their mesh's vertices; nothing else is checked.
PatchFit score_patch_fit(const Mesh& candidate, const Mesh& patch, const FitOptions& options = {});

}  // namespace mm
