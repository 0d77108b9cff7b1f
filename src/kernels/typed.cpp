// Typed rows: conversion of f16 / bf16 / q8_0 rows to f32 (the GEMM's packing, embedding
// lookups), the q8_0 activation quantizer and the q8_0 × q8 dot products of the decoding path.
#include <algorithm>
#include <cmath>
#include <cstring>

#include "internal.h"

namespace mm::kernels {

namespace detail {

namespace {

constexpr int kQ8PrefetchBlocks = 30;  // ~1 KB ahead in the row

MM_TARGET_AVX2 void f16_row_avx2(const uint16_t* src, int64_t n, float* out) {
  int64_t i = 0;
  for (; i + 8 <= n; i += 8) {
    _mm256_storeu_ps(out + i, _mm256_cvtph_ps(_mm_loadu_si128(reinterpret_cast<const __m128i*>(src + i))));
  }
  for (; i < n; ++i) out[i] = f16_to_f32(src[i]);
}

MM_TARGET_AVX2 void bf16_row_avx2(const uint16_t* src, int64_t n, float* out) {
  int64_t i = 0;
  for (; i + 8 <= n; i += 8) {
    const __m256i h = _mm256_cvtepu16_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(src + i)));
    _mm256_storeu_ps(out + i, _mm256_castsi256_ps(_mm256_slli_epi32(h, 16)));
  }
  for (; i < n; ++i) out[i] = bf16_to_f32(src[i]);
}

MM_TARGET_AVX2 void q8_0_row_avx2(const BlockQ8_0* blocks, int64_t n_blocks, float* out) {
  for (int64_t b = 0; b < n_blocks; ++b, out += kQ8Block) {
    const __m256 d = _mm256_set1_ps(_cvtsh_ss(blocks[b].d));
    for (int i = 0; i < kQ8Block; i += 8) {
      const __m128i q = _mm_loadl_epi64(reinterpret_cast<const __m128i*>(blocks[b].qs + i));
      _mm256_storeu_ps(out + i, _mm256_mul_ps(d, _mm256_cvtepi32_ps(_mm256_cvtepi8_epi32(q))));
    }
  }
}

// Σ over the blocks of d_w · d_x · (integer dot of the 32 int8 pairs). |w| ≤ 128 as unsigned
// bytes and |x| ≤ 127, so the pairwise int16 sums of maddubs cannot saturate.
MM_TARGET_AVX2 float dot_q8_avx2(const BlockQ8_0* w, const Q8Activation& x) {
  const __m256i ones = _mm256_set1_epi16(1);
  __m256 acc0 = _mm256_setzero_ps(), acc1 = _mm256_setzero_ps();
  int b = 0;
  auto block = [&](int i, __m256 acc) {
    // The hardware prefetchers alone leave a q8_0 row (1.06 bytes a value) latency-bound: measured
    // on one Zen 2 core, 8-10 GB/s without, 14-15 GB/s with (bench_kernels).
    _mm_prefetch(reinterpret_cast<const char*>(w + i + kQ8PrefetchBlocks), _MM_HINT_T0);
    const __m256i wq = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(w[i].qs));
    const __m256i xq = _mm256_load_si256(reinterpret_cast<const __m256i*>(x.qs + 32 * i));
    const __m256i prod = _mm256_maddubs_epi16(_mm256_sign_epi8(wq, wq), _mm256_sign_epi8(xq, wq));
    const __m256 sum = _mm256_cvtepi32_ps(_mm256_madd_epi16(prod, ones));
    // An explicit FMA: left to the compiler, the scaling and the sum are fused in one build and
    // not in another, and the batched tile must match this bit for bit.
    return _mm256_fmadd_ps(_mm256_set1_ps(_cvtsh_ss(w[i].d) * x.d[i]), sum, acc);
  };
  for (; b + 2 <= x.n_blocks; b += 2) {
    acc0 = block(b, acc0);
    acc1 = block(b + 1, acc1);
  }
  if (b < x.n_blocks) acc0 = block(b, acc0);
  return hsum256(_mm256_add_ps(acc0, acc1));
}

// dot_q8_avx2 of one row against S activations, the row's blocks read once: the same operations
// per activation, so each result equals dot_q8_avx2's bit for bit.
template <int S>
MM_TARGET_AVX2 void dot_q8_vectors_avx2(const BlockQ8_0* w, const Q8Activation* x, float* out, int64_t out_stride) {
  const __m256i ones = _mm256_set1_epi16(1);
  __m256 acc0[S], acc1[S];
  for (int s = 0; s < S; ++s) {
    acc0[s] = _mm256_setzero_ps();
    acc1[s] = _mm256_setzero_ps();
  }
  const int nb = x[0].n_blocks;
  auto block = [&](int i, __m256* acc) {
    _mm_prefetch(reinterpret_cast<const char*>(w + i + kQ8PrefetchBlocks), _MM_HINT_T0);
    const __m256i wq = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(w[i].qs));
    const __m256i w_abs = _mm256_sign_epi8(wq, wq);
    const float dw = _cvtsh_ss(w[i].d);
    for (int s = 0; s < S; ++s) {
      const __m256i xq = _mm256_load_si256(reinterpret_cast<const __m256i*>(x[s].qs + 32 * i));
      const __m256i prod = _mm256_maddubs_epi16(w_abs, _mm256_sign_epi8(xq, wq));
      const __m256 sum = _mm256_cvtepi32_ps(_mm256_madd_epi16(prod, ones));
      acc[s] = _mm256_fmadd_ps(_mm256_set1_ps(dw * x[s].d[i]), sum, acc[s]);
    }
  };
  int b = 0;
  for (; b + 2 <= nb; b += 2) {
    block(b, acc0);
    block(b + 1, acc1);
  }
  if (b < nb) block(b, acc0);
  for (int s = 0; s < S; ++s) out[s * out_stride] = hsum256(_mm256_add_ps(acc0[s], acc1[s]));
}

float dot_q8_portable(const BlockQ8_0* w, const Q8Activation& x) {
  float acc = 0.0f;
  for (int b = 0; b < x.n_blocks; ++b) {
    int32_t s = 0;
    for (int i = 0; i < kQ8Block; ++i) s += int32_t(w[b].qs[i]) * int32_t(x.qs[32 * b + i]);
    acc = std::fma(f16_to_f32(w[b].d) * x.d[b], float(s), acc);
  }
  return acc;
}

}  // namespace

void row_to_f32(DType dtype, const void* row, int64_t first, int64_t n, float* out) {
  const void* src = static_cast<const char*>(row) + dtype_row_bytes(dtype, first);
  if (active_isa() == Isa::portable || dtype == DType::f32) {
    dtype_to_f32(dtype, src, n, out);
  } else if (dtype == DType::f16) {
    f16_row_avx2(static_cast<const uint16_t*>(src), n, out);
  } else if (dtype == DType::bf16) {
    bf16_row_avx2(static_cast<const uint16_t*>(src), n, out);
  } else {
    q8_0_row_avx2(static_cast<const BlockQ8_0*>(src), n / kQ8Block, out);
  }
}

size_t q8_activation_floats(int k) {
  // nb scales rounded up to 8 floats, so the int8 values start on a 32-byte boundary.
  return ((size_t(k / kQ8Block) + 7) & ~size_t(7)) + size_t(k) / 4;
}

Q8Activation quantize_q8_activation_into(const float* x, int k, float* buf) {
  const int nb = k / kQ8Block;
  float* d = buf;
  auto* qs = reinterpret_cast<int8_t*>(buf + ((size_t(nb) + 7) & ~size_t(7)));
  for (int b = 0; b < nb; ++b) {
    const float* xb = x + b * kQ8Block;
    float amax = 0.0f;
    for (int i = 0; i < kQ8Block; ++i) amax = std::max(amax, std::fabs(xb[i]));
    const float db = amax / 127.0f;
    const float inv = db != 0.0f ? 1.0f / db : 0.0f;
    d[b] = db;
    for (int i = 0; i < kQ8Block; ++i) {
      qs[b * kQ8Block + i] = static_cast<int8_t>(std::clamp(std::nearbyint(xb[i] * inv), -127.0f, 127.0f));
    }
  }
  return {d, qs, nb};
}

Q8Activation quantize_q8_activation(const float* x, int k, int slot) {
  return quantize_q8_activation_into(x, k, thread_scratch(slot, q8_activation_floats(k)));
}

void dot_rows_q8(const Matrix& w, int64_t r0, int64_t n_rows, const Q8Activation& x, float* out) {
  const bool simd = active_isa() != Isa::portable;
  for (int64_t r = 0; r < n_rows; ++r) {
    const auto* row = static_cast<const BlockQ8_0*>(w.row(r0 + r));
    out[r] = simd ? dot_q8_avx2(row, x) : dot_q8_portable(row, x);
  }
}

void dot_rows_q8_vectors(const Matrix& w, int64_t r0, int64_t n_rows, int n_vectors, const Q8Activation* x,
                         float* out, int64_t out_stride) {
  const bool simd = active_isa() != Isa::portable;
  for (int64_t r = 0; r < n_rows; ++r) {
    const auto* row = static_cast<const BlockQ8_0*>(w.row(r0 + r));
    for (int s0 = 0; s0 < n_vectors; s0 += kVectorTile) {
      float* o = out + s0 * out_stride + r;
      if (!simd) {
        for (int s = s0; s < std::min(n_vectors, s0 + kVectorTile); ++s) out[s * out_stride + r] = dot_q8_portable(row, x[s]);
        continue;
      }
      switch (std::min(kVectorTile, n_vectors - s0)) {
        case 1: dot_q8_vectors_avx2<1>(row, x + s0, o, out_stride); break;
        case 2: dot_q8_vectors_avx2<2>(row, x + s0, o, out_stride); break;
        case 3: dot_q8_vectors_avx2<3>(row, x + s0, o, out_stride); break;
        default: dot_q8_vectors_avx2<4>(row, x + s0, o, out_stride); break;
      }
    }
  }
}

}  // namespace detail

void row_to_f32(const Matrix& w, int64_t r, float* out) { detail::row_to_f32(w.dtype, w.row(r), 0, w.cols, out); }

}  // namespace mm::kernels
