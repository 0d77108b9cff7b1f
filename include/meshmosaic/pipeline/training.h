// Training samples for the per-patch network, made by the same code inference uses
// (spec/meshmosaic.md section 3, "Training"): a random FPS+Voronoi segmentation (or inference's
// automatic one), BFS order and its waves, and for every patch exactly what run_meshmosaic would
// hand the model, with the input faces of its parents (or the oracle's output for them) standing
// in for generated faces. The training file format written by `meshmosaic-trainset` is
// documented in docs/demo-model.md.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "meshmosaic/core/status.h"
#include "meshmosaic/mesh/mesh.h"
#include "meshmosaic/mesh/preprocess.h"
#include "meshmosaic/pipeline/segment.h"
#include "meshmosaic/tokenizer/vocab.h"

namespace mm {

struct TrainingOptions {
  // The recipe's segmentation is random (redrawn with every seed); automatic (or components,
  // none) cuts the shape as inference does by default, so a model can also learn the very
  // patches `meshmosaic IN OUT` will hand it. Labels files are not supported here.
  SegmentMode segment = SegmentMode::random;
  // Mean input faces per patch of the random segmentation: N_seg = round(N_f / patch_faces *
  // U[0.5, 2.5]). The paper's 2000 suits a 9000-token window; scale it with the window
  // (patch_faces_for_window, which inference uses too). The largest patch in automatic mode.
  int patch_faces = 336;
  int n_points = 2048;            // per cloud; 0: no point clouds
  int max_boundary_faces = 512;
  double boundary_margin = 0.02;  // fraction of the shape's bounding-box diagonal, as --boundary-margin
  int up_axis = 1;                // as --up
  bool global_in_patch_frame = false;  // config global_frame == "patch"
  // Where the boundary faces come from. false: the input faces of the earlier patches. true: the
  // faces a perfect model would have generated for them, i.e. what `meshmosaic --oracle` has
  // assembled so far (each earlier patch requantized on its own grid, decoded, glued), so the
  // boundary tokens are exactly those inference would see after a perfect generation.
  bool oracle_boundary = false;
};

struct TrainingPatch {
  int32_t patch_id = 0;                // label of the segmentation
  int32_t order_index = 0;             // position in the generation sequence (waves in order, schedule.h)
  std::vector<int32_t> input_faces;    // faces of the (cleaned) mesh, ascending
  std::vector<int32_t> boundary_faces; // nearest first: input faces, or faces of the oracle's assembly
  std::vector<int32_t> boundary_patches;  // the patch of each boundary face (an earlier one)
  SimilarityTransform to_local;        // shape frame -> local frame
  std::vector<Token> boundary_tokens;  // in-frame tokens of the boundary faces, no BOS/EOS
  std::vector<Token> target_tokens;    // in-frame tokens of the patch's faces, no BOS/EOS
  std::vector<float> local_points;     // (n_points, 6): DeepMesh packing, local frame
  std::vector<float> global_points;    // (n_points, 6): whole shape, shape (or local) frame
};

struct TrainingDraw {
  Mesh mesh;                       // cleaned, in the shape frame ([-0.95, 0.95])
  std::vector<int32_t> labels;     // (n_faces): patch per face
  std::vector<int32_t> order;      // patch ids in the sequence run_meshmosaic assembles them (PatchSchedule::sequence)
  std::vector<TrainingPatch> patches;  // in that order
};

// One segmentation (options.segment; a random one differs per seed) of `mesh` (any frame; it is
// cleaned and normalised as by run_meshmosaic) under `seed`, and every patch's sample. The same
// (mesh, seed, options) give the same bytes. Point seeds follow run_meshmosaic's streams, so a
// patch without boundary gets exactly the clouds `meshmosaic IN OUT --segment S --seed N` would use.
// Errors: no faces after cleaning (bad_input), options out of range (usage).
Result<TrainingDraw> make_training_draw(Mesh mesh, uint64_t seed, const TrainingOptions& options);

// ---- the training file -----------------------------------------------------------------------

struct TrainsetOptions {
  std::vector<std::string> inputs;
  int draws = 1;            // segmentations per input
  uint64_t seed = 0;        // draw d of input i uses seed mix(seed, i, d)
  TrainingOptions training;
  std::string out;
};

// Bounds: at most 256 inputs, 100000 draws, 65536 points, 1e6 faces per patch; the file must
// stay under 16 GiB (checked as it grows).
inline constexpr int kMaxTrainsetInputs = 256;
inline constexpr int kMaxTrainsetDraws = 100000;
inline constexpr int kMaxTrainsetPoints = 65536;
inline constexpr uint64_t kMaxTrainsetBytes = 16ULL << 30;

struct TrainsetSummary {
  uint64_t samples = 0;
  uint64_t tokens = 0;  // target tokens over all samples
  uint64_t bytes = 0;
};

// Writes the samples of every draw of every input to options.out (atomically: a temporary file
// renamed at the end). Errors: options out of range (usage), unreadable input (bad_input),
// write failure (internal).
Result<TrainsetSummary> write_trainset(const TrainsetOptions& options);

}  // namespace mm
