// The point-cloud condition: Michelangelo's perceiver encoder (Fourier features, input
// projection, one cross-attention block over all points, self-attention blocks, ln_post), then
// DeepMesh's projections (cond_head_proj on token 0, cond_proj on the others, linear, LayerNorm).
// deepmesh-tokenizer-encoder.md part B; deepmesh-model.md §4.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "meshmosaic/core/status.h"
#include "meshmosaic/model/model.h"

namespace mm {

// points (n_points, 3 + point_feats): xyz then the point features (normals), used as given.
// Returns the encoder output (n_latents + 1, width) = ln_post(x).
Result<std::vector<float>> encode_points(const Model& model, const float* points, int64_t n_points,
                                         int n_threads);

// latents (n_latents + 1, width) → condition (n_latents + 1, n_embd).
Condition project_condition(const Model& model, const float* latents, int n_threads);

// Both steps.
Result<Condition> encode_condition(const Model& model, const float* points, int64_t n_points,
                                   int n_threads);

// ---- MeshMosaic extensions (meshmosaic.md §3) ------------------------------------------------

// Global condition: the same encoder and projections on the global cloud, then the Linear C→C
// `global_condition.proj` → (n_latents + 1, n_embd). Requires extensions.global_condition.
Result<Condition> encode_global_condition(const Model& model, const float* points, int64_t n_points,
                                          int n_threads);

// Boundary GRU token (n_embd): the tokens embedded with the decoder's `wte`, a 1-layer GRU with
// h0 = 0 and PyTorch's equations (gate order r, z, n)
//   r = σ(W_ir x + b_ir + W_hr h + b_hr),  z = σ(W_iz x + b_iz + W_hz h + b_hz),
//   n = tanh(W_in x + b_in + r ⊙ (W_hn h + b_hn)),  h' = (1 − z) ⊙ n + z ⊙ h,
// then `boundary_gru.proj` (H→C) on the final hidden state. An empty boundary runs the GRU on
// a single EOS. Requires extensions.boundary_gru; ids must be in the vocabulary.
Result<std::vector<float>> boundary_gru_token(const Model& model, std::span<const int32_t> tokens,
                                              int n_threads);

}  // namespace mm
