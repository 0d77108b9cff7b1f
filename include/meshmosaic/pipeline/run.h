// The main job behind `meshmosaic IN OUT`: the local-to-global pipeline of spec/meshmosaic.md
// section 2 (docs/pipeline.md explains every stage and decision).
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "meshmosaic/core/status.h"
#include "meshmosaic/kernels/dtype.h"
#include "meshmosaic/model/patch_engine.h"
#include "meshmosaic/pipeline/fit.h"
#include "meshmosaic/pipeline/generator.h"
#include "meshmosaic/pipeline/segment.h"

namespace mm {

// Limits of the batch options (usage errors outside them); candidates × parallel patches is the
// number of sequences decoding together, at most kMaxBatchSequences.
inline constexpr int kMaxCandidates = 16;
inline constexpr int kMaxParallelPatches = 64;
inline constexpr int kDefaultParallelPatches = 8;

// Fit (PatchFit::fit, in [0, 1]) below which a patch or the mesh is poor unless --min-fit says
// otherwise, and from which the mesh is called good (docs/pipeline.md: how they were chosen).
inline constexpr double kDefaultMinFit = 0.5;
inline constexpr double kGoodFit = 0.8;
// The exit code of `meshmosaic --require-fit` when the mesh is poor (the output is written).
inline constexpr int kExitPoorFit = 5;

// What replaces a patch that stays poor: nothing (it is kept as generated), or its input faces
// decimated with its border locked (docs/pipeline.md, "Fit and fallback").
enum class Fallback { none, decimate };
Result<Fallback> parse_fallback(const std::string& text);

struct PatchReport;
struct RunReport;

// The stages of a run, in order; `patches` is the loop of prepare, generate and assemble.
enum class RunStage { load, segment, order, patches, finish, write };
const char* run_stage_name(RunStage stage);

// What a progress callback is told: a stage ended (its seconds are in the report), or, with
// stage == patches and `patch` set, one patch was assembled.
struct RunProgress {
  RunStage stage = RunStage::load;
  double elapsed_seconds = 0;       // since the run began
  size_t patches_total = 0;         // known from the order stage on
  const PatchReport* patch = nullptr;
  const RunReport* report = nullptr;  // everything so far
};
using ProgressCallback = std::function<void(const RunProgress&)>;

struct RunOptions {
  std::string input_path;
  std::string output_path;        // may be empty when write_output is off
  bool write_output = true;       // off: every stage but the write (benchmarks); nothing is written
  std::string model_path;         // .mmw; empty with oracle
  bool oracle = false;            // self-test: tokenizer tokens instead of the network
  std::string segment = "auto";   // auto | random | components | none | labels:FILE
  int patch_faces = 0;            // 0: the model's (patch_faces_for_window; 2000 for DeepMesh, oracle)
  int up_axis = 1;                // 0 x, 1 y, 2 z
  double boundary_margin = 0.02;  // fraction of the shape's bounding-box diagonal
  int max_patch_tokens = 20000;
  int64_t max_faces = 0;          // 0: no limit
  uint64_t seed = 0;
  float temperature = 0.5f;
  bool grammar = false;           // sampler grammar mask
  int retries = 2;
  int candidates = 1;             // best of N per patch: sampled together, the best fit kept
  // Of the candidates after the first; unset: `temperature`, or 0.5 when that is 0 (greedy
  // candidates would all be the first).
  std::optional<float> candidate_temperature;
  // Patches generated together (the output does not depend on it); 0: kDefaultParallelPatches,
  // fewer when the candidates or the memory available call for it.
  int parallel_patches = 0;
  int64_t memory_limit_bytes = 0; // the batch's up-front check; 0: the memory available now
  // A patch below this fit is resampled while --retries allows (every candidate on its own) and
  // then counts as poor; unset: no resampling for fit, poor below kDefaultMinFit.
  std::optional<double> min_fit;
  Fallback fallback = Fallback::none;
  int threads = 0;                // 0: OpenMP default (all cores)
  DType kv_dtype = DType::f32;    // KV caches of the model: f32 | f16 | q8_0
  std::string report_path;        // JSON report, written atomically
  std::string dump_dir;           // per-patch meshes and the label file
  // A PNG of the input | the output, each coloured by patch (iso view, one frame), written after
  // the output; with write_output only.
  std::string preview_path;
  bool color_patches = false;     // face colours per patch (PLY; glTF as COLOR_0)
  // The input's vertex (or face) colours carried to the output's vertices from the nearest input
  // surface point (PLY, OBJ and glTF keep them); not with color_patches.
  bool keep_colors = false;
  const std::atomic<bool>* interrupt = nullptr;  // set by the app's SIGINT handler
  ProgressCallback progress;      // called after every stage and patch; the library prints nothing
};

constexpr int kPreviewCellSize = 480;  // pixels of each half of --preview's picture

// One candidate of a patch.
struct CandidateReport {
  size_t generated_tokens = 0;
  std::string stop_reason;
  int attempts = 0;
  size_t faces = 0;  // decoded
  PatchFit fit;      // against the patch's input faces, local frame
};

struct PatchReport {
  int32_t id = 0;
  int32_t wave = 0;
  std::vector<int32_t> parents;
  std::vector<CandidateReport> candidates;
  size_t chosen = 0;  // the candidate assembled
  size_t input_faces = 0;
  size_t boundary_faces = 0;
  int prompt_tokens = 0;
  size_t generated_tokens = 0;
  size_t output_faces = 0;        // in the output (after a fallback: of the decimated input faces)
  std::string stop_reason;
  int attempts = 0;
  PatchFit fit;                   // of the chosen candidate
  bool poor = false;              // fit.fit below the run's min_fit
  bool fell_back = false;         // replaced by its decimated input faces
  double displacement[3] = {0, 0, 0};
  size_t merged_vertices = 0, duplicate_faces = 0, split_faces = 0;
  double seconds = 0;
  double tokens_per_second = 0;
};

struct RunReport {
  std::vector<PatchReport> patches;
  std::string generator;
  size_t input_vertices = 0, input_faces = 0;
  size_t input_points = 0;  // a point cloud's (its input_faces are 0)
  std::vector<std::string> input_notes;  // what the reader skipped on purpose (ReadOptions::notes)
  size_t output_vertices = 0, output_faces = 0;
  size_t patches_total = 0, patches_generated = 0;
  size_t waves = 0;
  int candidates = 1, parallel_patches = 1;  // parallel_patches: as the run chose it
  bool stopped_at_max_faces = false;
  size_t boundary_edges = 0, non_manifold_edges = 0;
  size_t generated_tokens = 0;
  // The output against the input in the shape frame (docs/pipeline.md, "Fit and fallback").
  PatchFit fit;
  double min_fit = kDefaultMinFit;
  bool input_closed = false;
  size_t poor_patches = 0;      // as generated
  size_t fallback_patches = 0;  // replaced by their decimated input faces
  size_t zipped_seams = 0;      // seam loops closed by a strip between a fallback and its neighbours
  size_t poor_patches_kept() const;  // poor and not fallen back
  // Poor: the mesh's fit below min_fit, or a poor patch kept as it was generated.
  bool poor() const;
  const char* fit_words() const;  // good (fit >= kGoodFit), fair, or poor
  // Seconds per stage: they sum to total_seconds but for the progress callbacks' own time.
  // prepare: boundary, local frame, point clouds; generate: also decoding and scoring every
  // candidate; finish: the fallback pass, orientation, the mesh's fit, edge counts.
  double load_seconds = 0, segment_seconds = 0, order_seconds = 0, prepare_seconds = 0, generate_seconds = 0,
         assemble_seconds = 0, finish_seconds = 0, write_seconds = 0, total_seconds = 0;
  nlohmann::json to_json() const;
};

// Builds the generator for a model file (set by the model module; empty until linked in).
// How a model generator runs the engine.
struct EngineOptions {
  int threads = 0;               // 0: OpenMP default (all cores)
  DType kv_dtype = DType::f32;   // of the KV caches: f32 | f16 | q8_0
};
using GeneratorFactory =
    std::function<Result<std::unique_ptr<PatchGenerator>>(const std::string& model_path, const EngineOptions& engine)>;

// Checks every option and the output paths before any work, so a bad call fails fast and no
// partial file is ever left behind.
Result<RunReport> run_meshmosaic(const RunOptions& options, const GeneratorFactory& make_generator = {});

}  // namespace mm
