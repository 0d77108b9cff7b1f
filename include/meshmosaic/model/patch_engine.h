// One MeshMosaic patch through the engine (meshmosaic.md §3): the cross-attention context built
// from the local point cloud (+ the global cloud, + the boundary GRU token, as the config's
// extensions say), the prompt (boundary tokens + BOS with the boundary prefix, else BOS), then
// sampling to EOS or the budget. This is the call the pipeline makes once per patch.
#pragma once

#include <cstdint>
#include <functional>
#include <span>
#include <vector>

#include "meshmosaic/core/status.h"
#include "meshmosaic/model/model.h"
#include "meshmosaic/model/sampler.h"

namespace mm {

struct PatchInputs {
  // (n_local, 3 + point_feats): xyz then normals, in the model's point frame.
  const float* local_points = nullptr;
  int64_t n_local = 0;
  // (n_global, 3 + point_feats), or null. Used only when the config's global_condition is on.
  const float* global_points = nullptr;
  int64_t n_global = 0;
  // Tokens of the neighbouring, already generated faces (no BOS/EOS), in the patch's frame.
  // Used by the boundary GRU and the boundary prefix when they are on; ignored otherwise.
  // At most max_boundary_tokens(config) tokens (check_boundary_tokens).
  std::span<const int32_t> boundary_tokens;
};

struct PatchSampling {
  SamplerOptions sampler;
  bool grammar = false;           // mask tokens the detokenizer cannot use (off = DeepMesh)
  int64_t max_new_tokens = 90000; // EOS not counted
  // Called after every drawn token; return false to stop (interrupts). Optional.
  std::function<bool(int32_t token, int64_t n_generated)> on_token;
  // Teacher forcing (the replay benchmark): tokens fed in place of the draws, GenerateOptions::forced.
  std::span<const int32_t> forced;
};

struct PatchOutput {
  std::vector<int32_t> tokens;  // generated tokens: no prompt, no BOS, no EOS
  StopReason stop = StopReason::budget;
  int64_t prompt_tokens = 0;       // boundary prefix (if on) + BOS
  int64_t boundary_tokens_cut = 0; // boundary tokens left out of the prefix to fit the window
  int attempts = 1;                // sequences run for this output (retries included)
  double encode_seconds = 0.0;  // condition: encoder(s), projections, GRU (once per patch)
  double prefill_seconds = 0.0; // the prompt(s)
  // Prefill + sampling loop. In a batch, each step's wall time is shared out evenly among the
  // sequences it advanced, so the outputs' times add up to the batch's.
  double decode_seconds = 0.0;
  double seconds() const { return encode_seconds + decode_seconds; }
};

// Most tokens a boundary of max_boundary_faces faces can serialise to: 9 per face (a face that
// is a fan of its own writes P* B O for the centre and up to P B O for each neighbour).
int64_t max_boundary_tokens(const ModelConfig& config);

// Checks boundary tokens against the config, for the extensions that read them (none when the
// GRU and the prefix are off): every id must be a mesh token (0 … BOS − 1: no BOS, no EOS), at
// most max_boundary_tokens() of them, and with the prefix on, a prompt must be possible
// (build_patch_prompt finds a fan start to cut at). Errors are bad_input and name the limit.
Status check_boundary_tokens(const ModelConfig& config, std::span<const int32_t> boundary_tokens);

// The cross-attention context, (context_tokens, n_embd): local 257, then global 257, then the
// GRU token, those that the config switches on. Flags off: exactly encode_condition(local).
// Errors: no local cloud; global_condition on and no global cloud; bad boundary tokens.
Result<Condition> build_patch_condition(const Model& model, const PatchInputs& inputs, int n_threads);

// [boundary tokens…, BOS] when boundary_prefix is on, else [BOS]. The prompt must fit one window
// (window tokens): a longer boundary is cut from the front at the first fan start (P*) that
// leaves at most window − 1 tokens, so the kept prefix is a well-formed stream of whole fans
// (decision). If no fan start allows that (check_boundary_tokens reports it as an error), the last
// window − 1 tokens are kept. The GRU always reads the whole, uncut boundary.
std::vector<int32_t> build_patch_prompt(const ModelConfig& config, std::span<const int32_t> boundary_tokens);

// kv_dtype: of the session's KV caches (Session::create).
Result<PatchOutput> generate_patch(const Model& model, const PatchInputs& inputs, const PatchSampling& sampling,
                                   int n_threads, DType kv_dtype = DType::f32);

// Several candidates of one patch (best of N): the condition and its K/V encoded once, one
// sequence per sampling (a seed each) decoded together, a weight read per step for all.
// Candidate i is exactly what generate_patch gives for samplings[i] alone.
Result<std::vector<PatchOutput>> generate_patch_candidates(const Model& model, const PatchInputs& inputs,
                                                           std::span<const PatchSampling> samplings, int n_threads,
                                                           DType kv_dtype = DType::f32);

// One patch of a batched run: its condition's inputs and how each candidate is sampled.
struct PatchJob {
  PatchInputs inputs;
  int candidates = 1;
  int max_attempts = 1;  // per candidate: 1 + retries
  // The sampling of a candidate's attempt (its seed, above all).
  std::function<PatchSampling(int candidate, int attempt)> sampling;
  // Whether an attempt's output is kept; false: the candidate is tried again, on the same
  // condition, while attempts remain (an empty decode). Called for every attempt that ends but
  // an interrupted one, the last included. Optional: every output is kept.
  std::function<bool(int candidate, const PatchOutput& output)> accept;
};

// Most sequences generate_patches steps together.
inline constexpr int kMaxBatchSequences = 64;

// Every candidate of every job, with at most `max_sequences` sequences stepping together
// (continuous batching): sequences start in job then candidate order as others end, a retry
// right after its failed attempt. A job's condition (encoder, its K/V) is encoded when its first
// sequence starts and freed after its last ends, so at most about max_sequences conditions are
// held. result[j][c] is exactly generate_patch(jobs[j].inputs, sampling(c, a)) for the last
// attempt a that ran, at any max_sequences and thread count. Stops at the first error.
Result<std::vector<std::vector<PatchOutput>>> generate_patches(const Model& model, std::span<const PatchJob> jobs,
                                                               int max_sequences, int n_threads,
                                                               DType kv_dtype = DType::f32);

}  // namespace mm
