// Plain scalar reference kernels: the obvious loops, sums in double. The optimised kernels in
// kernels.h are tested against these; nothing in the engine calls them.
#pragma once

#include <cstdint>

#include "meshmosaic/kernels/kernels.h"

namespace mm::kernels::ref {

// y (m, n) = x (m, k) · wᵀ + bias, w (n, k), contiguous rows.
void linear(const float* x, const float* w, const float* bias, float* y, int m, int n, int k);
// c (m, n) = a (m, k) · b, b (k, n).
void gemm_nn(const float* a, const float* b, float* c, int m, int n, int k);
void rmsnorm(const float* x, const float* weight, float* y, int m, int n, float eps);
void layernorm(const float* x, const float* weight, const float* bias, float* y, int m, int n,
               float eps);
void softmax(float* x, int n);
void silu(float* x, int64_t n);
void gelu(float* x, int64_t n);
void rope_apply(float* x, int dim, const float* cos_t, const float* sin_t);
void attention(const AttentionArgs& args);

// y (n) = w · x for a q8_0 matrix w (n, k) by its definition: x quantized per block of 32
// (d = max|x| / 127, q = x / d rounded to nearest, ties to even), then Σ_b d_w · d_x · Σ q_w q_x,
// summed in double.
void matvec_q8_0(const BlockQ8_0* w, int n, int k, const float* x, float* y);

// y (n) = w · x for a bf16 matrix w (n, k) as vdpbf16ps reads it: x rounded to bf16 (nearest,
// ties to even), subnormal bf16 values of w or x as zero; summed in double.
void matvec_bf16_dot(const uint16_t* w, int n, int k, const float* x, float* y);

}  // namespace mm::kernels::ref
