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
};

struct PatchOutput {
  std::vector<int32_t> tokens;  // generated tokens: no prompt, no BOS, no EOS
  StopReason stop = StopReason::budget;
  int64_t prompt_tokens = 0;       // boundary prefix (if on) + BOS
  int64_t boundary_tokens_cut = 0; // boundary tokens left out of the prefix to fit the window
  double encode_seconds = 0.0;  // condition: encoder(s), projections, GRU
  double decode_seconds = 0.0;  // prefill + sampling loop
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
// Candidate i is exactly what generate_patch gives for samplings[i] alone; encode_seconds and
// decode_seconds are those of the whole batch.
Result<std::vector<PatchOutput>> generate_patch_candidates(const Model& model, const PatchInputs& inputs,
                                                           std::span<const PatchSampling> samplings, int n_threads,
                                                           DType kv_dtype = DType::f32);

}  // namespace mm
