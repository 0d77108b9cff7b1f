// The point-cloud condition: Michelangelo's perceiver encoder (Fourier features, input
// projection, one cross-attention block over all points, self-attention blocks, ln_post), then
// DeepMesh's projections (cond_head_proj on token 0, cond_proj on the others, linear, LayerNorm).
// deepmesh-tokenizer-encoder.md part B; deepmesh-model.md §4.
#pragma once

#include <cstdint>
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

}  // namespace mm
