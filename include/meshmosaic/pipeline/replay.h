// Time per mesh at real model size (`meshmosaic-bench --replay MESH --model M`): the whole
// pipeline of `meshmosaic MESH OUT --model M`, with the model doing all of its work per patch —
// the condition (encoder, + global cloud and GRU token when the config has them), the prefill of
// the prompt (boundary prefix + BOS), one sampler draw and one decoding step per token — while
// the tokens fed back into the model are the oracle's (each patch's own input faces, cut to the
// budget). So the token count is that of a faithful rebuild and the assembled mesh is the oracle
// run's: the same as `meshmosaic MESH OUT --oracle --patch-faces P` with P the model's patch size
// (ReplayReport::patch_faces), for models with the default 512 boundary faces.
//
// Decoding follows the engine's generation loop exactly (sampler.h `generate`): a patch that ends
// with EOS steps every generated token (n steps for n tokens, then the EOS draw); a patch cut by
// the budget does not step its last token (n − 1 steps). What the model samples is drawn and
// discarded.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "meshmosaic/core/status.h"
#include "meshmosaic/pipeline/run.h"

namespace mm {

// One patch of the replay generator (a replay never retries). With several candidates each
// replays the oracle's tokens (what a real candidate costs), and the figures are their sums.
// Decoding seconds of sequences that step together are shared out among them (PatchOutput).
struct ReplayPatch {
  int32_t id = -1;               // patch id (filled in by run_replay from the run's report)
  int candidates = 0;
  int64_t prompt_tokens = 0;     // boundary prefix (if on) + BOS, as prefilled
  int64_t generated_tokens = 0;  // the oracle's tokens, cut to the budget (no BOS, no EOS)
  int64_t decode_steps = 0;      // decoding steps (the loop's, as the session counts its tokens)
  double oracle_seconds = 0;     // tokenizing the patch's faces (not part of a real rebuild)
  double encoder_seconds = 0;    // build_patch_condition + the condition K/V
  double prefill_seconds = 0;    // Session::create and begin on the prompt, and the first draw
  double decode_seconds = 0;     // the draws and steps
};

struct DTypeCount {
  std::string dtype;  // "f32", "f16", "bf16", "q8_0"
  int64_t tensors = 0;
  uint64_t bytes = 0;
};

// What the replay generator records while the pipeline runs. The factory fills the model's part.
struct ReplayLog {
  double model_load_seconds = 0;
  int64_t parameters = 0;
  uint64_t model_file_bytes = 0;
  std::vector<DTypeCount> dtypes;  // the file's tensors by dtype, in dtype order
  int patch_faces = 0;             // patch_faces_for_window of the model's window
  int threads = 0;                 // threads the engine runs with
  std::string kv_dtype = "f32";    // of its KV caches
  std::vector<ReplayPatch> patches;
};

// The factory to give run_meshmosaic: each generator it makes loads the model (load_pipeline_model),
// answers every patch with the oracle's tokens after doing the model's work on them, and appends
// one ReplayPatch per call to *log. Its decode convention is the oracle's (no x/z swap: the tokens
// are the tokenizer's); clouds, boundary size and patch size are the model's.
GeneratorFactory replay_generator_factory(std::shared_ptr<ReplayLog> log);

struct ReplayOptions {
  std::string input_path;
  std::string model_path;
  int threads = 0;  // 0: OpenMP default (all cores)
  DType kv_dtype = DType::f32;  // KV caches of the model
  // The pipeline's options, with meshmosaic's defaults (RunOptions).
  std::string segment = RunOptions{}.segment;
  int patch_faces = RunOptions{}.patch_faces;  // 0: the model's
  int up_axis = RunOptions{}.up_axis;
  double boundary_margin = RunOptions{}.boundary_margin;
  int max_patch_tokens = RunOptions{}.max_patch_tokens;
  uint64_t seed = RunOptions{}.seed;              // point-cloud sampling (and the discarded draws)
  float temperature = RunOptions{}.temperature;   // of the discarded draws
  int candidates = RunOptions{}.candidates;       // each candidate replays the oracle's tokens
  int parallel_patches = RunOptions{}.parallel_patches;
  std::string output_path;  // the assembled mesh; empty: nothing is written
  std::string json_path;    // ReplayReport::to_json(), written atomically; empty: none
  ProgressCallback progress;  // run_meshmosaic's progress events
};

struct ReplayReport {
  std::string input_path, model_path;
  RunReport run;  // stages, per-patch figures and output counts of run_meshmosaic
  std::vector<ReplayPatch> patches;  // one per entry of run.patches, same order
  std::string isa;
  std::string kv_dtype;
  int threads = 0;
  int patch_faces = 0;  // the segmentation bound used
  int64_t parameters = 0;
  uint64_t model_file_bytes = 0;
  std::vector<DTypeCount> dtypes;
  double load_average_start = 0, load_average_end = 0;  // 1-minute load average (shared machines)
  double cpu_share = 0;  // process CPU time / (wall time · threads) over the run
  int64_t peak_rss_bytes = 0;

  // The stages partition the wall time (total = the sum, `other_seconds` being what no stage
  // covers): load (mesh + model), segment (and order), prepare (boundary, local frame, point clouds), encoder,
  // prefill, decode, oracle (the tokenizer standing in for the draws), generate_other (decoding
  // tokens to faces and the rest of each patch's generate step), assemble (and finish), write, other.
  double load_seconds = 0, model_load_seconds = 0 /* part of load */, segment_seconds = 0, prepare_seconds = 0,
         encoder_seconds = 0, prefill_seconds = 0, decode_seconds = 0, oracle_seconds = 0,
         generate_other_seconds = 0, assemble_seconds = 0, write_seconds = 0, other_seconds = 0, total_seconds = 0;
  int64_t prompt_tokens = 0, generated_tokens = 0, decode_steps = 0;

  double faces_per_minute() const;          // output faces / total minutes
  double decode_tokens_per_second() const;  // generated tokens / decode seconds
  double prefill_tokens_per_second() const;
  std::string to_json() const;   // one object, one line
  std::string to_table() const;
};

// run_meshmosaic with replay_generator_factory (no retries: a retry would replay the same tokens),
// timed. Errors as run_meshmosaic's: a missing, malformed or faceless mesh is bad_input, a
// missing or corrupt model is model; a bad option is usage.
Result<ReplayReport> run_replay(const ReplayOptions& options);

}  // namespace mm
