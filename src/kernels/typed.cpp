// Typed rows: conversion of f16 / bf16 / q8_0 rows to f32 (the GEMM's packing, embedding
// lookups), the q8_0 activation quantizer and the q8_0 × q8 dot products of the decoding path,
// and the vdpbf16ps bf16 products of AVX-512 BF16.
#include <algorithm>
#include <cmath>
#include <cstring>

#include "internal.h"

namespace mm::kernels {

namespace detail {

namespace {

constexpr int kQ8PrefetchBlocks = 30;  // ~1 KB ahead in the row
// The VNNI kernel reads about twice as fast and needs more in flight: on one Zen 5 VM, 2 threads,
// (5120, 1280) products, 35-40 GB/s with 30 blocks, 40-42 with 60, 42-44 with 120 (bench_kernels).
constexpr int kQ8VnniPrefetchBlocks = 120;  // ~4 KB ahead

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

// The AVX-512 VNNI form of dot_q8_avx2, two blocks per 512-bit step. vpdpbusd sums the same four
// adjacent products into each int32 lane as maddubs + madd do (exactly: integers), the low half
// of the accumulator is dot_q8_avx2's acc0 (even blocks) and the high half its acc1, and the
// scales are the same f32 products: the result is dot_q8_avx2's bit for bit.
MM_TARGET_AVX512_BF16 inline __m512i q8_pair_values(const BlockQ8_0* w) {
  return _mm512_inserti64x4(_mm512_castsi256_si512(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(w[0].qs))),
                            _mm256_loadu_si256(reinterpret_cast<const __m256i*>(w[1].qs)), 1);
}

// (16) the scales of blocks w[0] and w[1], each eight times.
MM_TARGET_AVX512_BF16 inline __m512 q8_pair_scales(const BlockQ8_0* w) {
  const __m256i d = _mm256_inserti128_si256(_mm256_castsi128_si256(_mm_set1_epi16(static_cast<short>(w[0].d))),
                                            _mm_set1_epi16(static_cast<short>(w[1].d)), 1);
  return _mm512_cvtph_ps(d);
}

// The int32 lanes of x · w for two blocks: (x + 128) · w by vpdpbusd (x + 128 is the unsigned
// operand, w the signed one) on top of neg_corr = −128 · Σ w, the same four-product sums as
// maddubs + madd give, exactly (integers). neg_corr depends on the row only: a tile computes it
// once for all its vectors.
MM_TARGET_AVX512_BF16 inline __m512i q8_neg_corr(__m512i wq) {
  return _mm512_sub_epi32(_mm512_setzero_si512(), _mm512_dpbusd_epi32(_mm512_setzero_si512(), _mm512_set1_epi8(char(0x80)), wq));
}

// The odd last block: dot_q8_avx2's step on acc0.
MM_TARGET_AVX512_BF16 inline __m256 q8_last_block(const BlockQ8_0& w, const Q8Activation& x, int b, __m256 acc) {
  const __m256i wq = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(w.qs));
  const __m256i xu = _mm256_load_si256(reinterpret_cast<const __m256i*>(x.qu + 32 * b));
  const __m256i neg_corr = _mm256_sub_epi32(_mm256_setzero_si256(),
                                            _mm256_dpbusd_epi32(_mm256_setzero_si256(), _mm256_set1_epi8(char(0x80)), wq));
  const __m256 sum = _mm256_cvtepi32_ps(_mm256_dpbusd_epi32(neg_corr, xu, wq));
  return _mm256_fmadd_ps(_mm256_set1_ps(_cvtsh_ss(w.d) * x.d[b]), sum, acc);
}

// One row against S activations, the row's blocks read and prepared once (S = 1: one product),
// over blocks [b0, b1) (b0 even; b1 even, or the row's last): a slice starting past 0 takes the
// accumulators from acc (S, 32 floats each), one ending before the row's end leaves them there
// (detail::for_each_row_slice). The blocks from `ahead` on are prefetched as the slice is read.
template <int S>
MM_TARGET_AVX512_BF16 void dot_q8_vectors_vnni(const BlockQ8_0* w, const Q8Activation* x, int b0, int b1, float* acc,
                                               float* out, int64_t out_stride, const BlockQ8_0* ahead) {
  __m512 sum_of[S];
  for (int s = 0; s < S; ++s) sum_of[s] = b0 == 0 ? _mm512_setzero_ps() : _mm512_load_ps(acc + 32 * s);
  const int nb = x[0].n_blocks;
  int b = b0;
  for (; b + 2 <= b1; b += 2) {
    _mm_prefetch(reinterpret_cast<const char*>(ahead + (b - b0)), _MM_HINT_T0);
    _mm_prefetch(reinterpret_cast<const char*>(ahead + (b - b0) + 1), _MM_HINT_T0);
    const __m512i wq = q8_pair_values(w + b);
    const __m512i neg_corr = q8_neg_corr(wq);
    const __m512 dw = q8_pair_scales(w + b);
    for (int s = 0; s < S; ++s) {
      const __m512i xu = _mm512_loadu_si512(x[s].qu + 32 * b);
      const __m512 sum = _mm512_cvtepi32_ps(_mm512_dpbusd_epi32(neg_corr, xu, wq));
      sum_of[s] = _mm512_fmadd_ps(_mm512_mul_ps(dw, _mm512_loadu_ps(x[s].d8 + 8 * b)), sum, sum_of[s]);
    }
  }
  if (b1 < nb) {
    for (int s = 0; s < S; ++s) _mm512_store_ps(acc + 32 * s, sum_of[s]);
    return;
  }
  for (int s = 0; s < S; ++s) {
    __m256 acc0 = _mm512_castps512_ps256(sum_of[s]);
    const __m256 acc1 = _mm512_extractf32x8_ps(sum_of[s], 1);
    if (b < nb) acc0 = q8_last_block(w[b], x[s], b, acc0);
    out[s * out_stride] = hsum256(_mm256_add_ps(acc0, acc1));
  }
}

// Four short rows (at most kShortQ8Blocks blocks: a head's keys) against x at once, on rows
// ldw blocks apart: dot_q8_vectors_vnni<1>'s operations on each row, interleaved so that the four
// rows' chains overlap, and the four final sums reduced together by a transpose in hsum256's order
// ((s0 + s2) + (s1 + s3)): the bits of one row at a time. Measured on a Zen 5 VM, one thread, 2000
// keys of 128 values in L2: 4.0 ns a key against 4.3 (3.7 without the prefetches, which 16
// layers of caches from memory on 2 threads need: 5.45 against 5.7 ns a key and head).
constexpr int kShortQ8Blocks = 8;

MM_TARGET_AVX512_BF16 void dot_four_short_rows_q8_vnni(const BlockQ8_0* w, int64_t ldw, const Q8Activation& x,
                                                       float* out) {
  const int nb = x.n_blocks;
  const char* ahead = reinterpret_cast<const char*>(w + kQ8VnniPrefetchBlocks);
  for (int64_t c = 0; c < 4 * ldw * kQ8BlockBytes; c += 64) _mm_prefetch(ahead + c, _MM_HINT_T0);
  __m512 sum[4];
  for (int r = 0; r < 4; ++r) sum[r] = _mm512_setzero_ps();
  int b = 0;
  for (; b + 2 <= nb; b += 2) {
    const __m512i xu = _mm512_loadu_si512(x.qu + 32 * b);
    const __m512 dx = _mm512_loadu_ps(x.d8 + 8 * b);
    for (int r = 0; r < 4; ++r) {
      const BlockQ8_0* pair = w + r * ldw + b;
      const __m512i wq = q8_pair_values(pair);
      const __m512 dot = _mm512_cvtepi32_ps(_mm512_dpbusd_epi32(q8_neg_corr(wq), xu, wq));
      sum[r] = _mm512_fmadd_ps(_mm512_mul_ps(q8_pair_scales(pair), dx), dot, sum[r]);
    }
  }
  __m128 v[4];
  for (int r = 0; r < 4; ++r) {
    __m256 acc0 = _mm512_castps512_ps256(sum[r]);
    if (b < nb) acc0 = q8_last_block(w[r * ldw + b], x, b, acc0);
    const __m256 a = _mm256_add_ps(acc0, _mm512_extractf32x8_ps(sum[r], 1));
    v[r] = _mm_add_ps(_mm256_castps256_ps128(a), _mm256_extractf128_ps(a, 1));
  }
  _MM_TRANSPOSE4_PS(v[0], v[1], v[2], v[3]);
  _mm_storeu_ps(out, _mm_add_ps(_mm_add_ps(v[0], v[2]), _mm_add_ps(v[1], v[3])));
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

// R bf16 rows against xb by vdpbf16ps.
template <int R>
MM_TARGET_AVX512_BF16 inline void dot_rows_bf16_dp_avx512(const uint16_t* w, int64_t ldw, const uint16_t* xb, int k,
                                                         float* out) {
  __m512 acc0[R], acc1[R];
  for (int r = 0; r < R; ++r) {
    acc0[r] = _mm512_setzero_ps();
    acc1[r] = _mm512_setzero_ps();
  }
  int p = 0;
  for (; p + 64 <= k; p += 64) {
    const auto x0 = (__m512bh)_mm512_load_si512(xb + p);
    const auto x1 = (__m512bh)_mm512_load_si512(xb + p + 32);
    for (int r = 0; r < R; ++r) {
      const uint16_t* wr = w + r * ldw + p;
      acc0[r] = _mm512_dpbf16_ps(acc0[r], (__m512bh)_mm512_loadu_si512(wr), x0);
      acc1[r] = _mm512_dpbf16_ps(acc1[r], (__m512bh)_mm512_loadu_si512(wr + 32), x1);
    }
  }
  if (p < k) {
    const int n = std::min(32, k - p);
    const auto mask = static_cast<__mmask32>(n == 32 ? ~0u : (1u << n) - 1u);
    const auto x0 = (__m512bh)_mm512_load_si512(xb + p);
    for (int r = 0; r < R; ++r) {
      acc0[r] = _mm512_dpbf16_ps(acc0[r], (__m512bh)_mm512_maskz_loadu_epi16(mask, w + r * ldw + p), x0);
    }
    p += 32;
  }
  if (p < k) {
    const auto mask = static_cast<__mmask32>((1u << (k - p)) - 1u);
    const auto x1 = (__m512bh)_mm512_load_si512(xb + p);
    for (int r = 0; r < R; ++r) {
      acc1[r] = _mm512_dpbf16_ps(acc1[r], (__m512bh)_mm512_maskz_loadu_epi16(mask, w + r * ldw + p), x1);
    }
  }
  for (int r = 0; r < R; ++r) out[r] = _mm512_reduce_add_ps(_mm512_add_ps(acc0[r], acc1[r]));
}

// One bf16 row against S vectors, the row loaded once per step: per vector the operations of
// dot_rows_bf16_dp_avx512, over columns [p0, p1) (p0 a multiple of 64; p1 a multiple of 64, or
// k) with the accumulators carried in acc (S, 2, 16) as dot_q8_vectors_vnni does; `ahead`, when
// set, is prefetched as the slice is read.
template <int S>
MM_TARGET_AVX512_BF16 void dot_row_bf16_dp_vectors_avx512(const uint16_t* w, const uint16_t* const* xb, int p0, int p1,
                                                          int k, float* acc, float* out, int64_t out_stride,
                                                          const uint16_t* ahead) {
  __m512 acc0[S], acc1[S];
  for (int s = 0; s < S; ++s) {
    acc0[s] = p0 == 0 ? _mm512_setzero_ps() : _mm512_load_ps(acc + 32 * s);
    acc1[s] = p0 == 0 ? _mm512_setzero_ps() : _mm512_load_ps(acc + 32 * s + 16);
  }
  int p = p0;
  for (; p + 64 <= p1; p += 64) {
    if (ahead) {
      _mm_prefetch(reinterpret_cast<const char*>(ahead + (p - p0)), _MM_HINT_T0);
      _mm_prefetch(reinterpret_cast<const char*>(ahead + (p - p0) + 32), _MM_HINT_T0);
    }
    const auto w0 = (__m512bh)_mm512_loadu_si512(w + p);
    const auto w1 = (__m512bh)_mm512_loadu_si512(w + p + 32);
    for (int s = 0; s < S; ++s) {
      acc0[s] = _mm512_dpbf16_ps(acc0[s], w0, (__m512bh)_mm512_load_si512(xb[s] + p));
      acc1[s] = _mm512_dpbf16_ps(acc1[s], w1, (__m512bh)_mm512_load_si512(xb[s] + p + 32));
    }
  }
  if (p1 < k) {
    for (int s = 0; s < S; ++s) {
      _mm512_store_ps(acc + 32 * s, acc0[s]);
      _mm512_store_ps(acc + 32 * s + 16, acc1[s]);
    }
    return;
  }
  if (p < k) {
    const int n = std::min(32, k - p);
    const auto w0 = (__m512bh)_mm512_maskz_loadu_epi16(static_cast<__mmask32>(n == 32 ? ~0u : (1u << n) - 1u), w + p);
    for (int s = 0; s < S; ++s) acc0[s] = _mm512_dpbf16_ps(acc0[s], w0, (__m512bh)_mm512_load_si512(xb[s] + p));
    p += 32;
  }
  if (p < k) {
    const auto w1 = (__m512bh)_mm512_maskz_loadu_epi16(static_cast<__mmask32>((1u << (k - p)) - 1u), w + p);
    for (int s = 0; s < S; ++s) acc1[s] = _mm512_dpbf16_ps(acc1[s], w1, (__m512bh)_mm512_load_si512(xb[s] + p));
  }
  for (int s = 0; s < S; ++s) out[s * out_stride] = _mm512_reduce_add_ps(_mm512_add_ps(acc0[s], acc1[s]));
}

MM_TARGET_AVX512_BF16 void round_bf16_avx512(const float* x, int k, uint16_t* out) {
  int i = 0;
  for (; i + 16 <= k; i += 16) {
    _mm256_store_si256(reinterpret_cast<__m256i*>(out + i), (__m256i)_mm512_cvtneps_pbh(_mm512_loadu_ps(x + i)));
  }
  if (i < k) {
    const auto mask = static_cast<__mmask16>((1u << (k - i)) - 1u);
    _mm256_store_si256(reinterpret_cast<__m256i*>(out + i), (__m256i)_mm512_cvtneps_pbh(_mm512_maskz_loadu_ps(mask, x + i)));
  }
}

}  // namespace

size_t bf16_activation_floats(int k) { return (size_t(k + 31) / 32) * 16; }

const uint16_t* round_bf16_activation_into(const float* x, int k, float* buf) {
  auto* out = reinterpret_cast<uint16_t*>(buf);
  const int padded = (k + 31) / 32 * 32;
  std::fill(out + k / 16 * 16, out + padded, uint16_t(0));
  round_bf16_avx512(x, k, out);
  return out;
}

void dot_rows_bf16_dp(const Matrix& w, int64_t r0, int64_t n_rows, const uint16_t* xb, float* out) {
  const auto* rows = static_cast<const uint16_t*>(w.row(r0));
  const int64_t ldw = w.row_stride;
  const int k = int(w.cols);
  int64_t r = 0;
  // Eight rows at a time without software prefetch: on a Zen 5 VM, 2 threads, (5120, 1280)
  // products, 0.69-0.77 of the read bandwidth, against 0.62-0.67 two rows at a time, 0.68-0.73
  // four (with or without a 2 KB prefetch) and 0.64-0.69 eight with that prefetch (bench_kernels).
  for (; r + 8 <= n_rows; r += 8) dot_rows_bf16_dp_avx512<8>(rows + r * ldw, ldw, xb, k, out + r);
  for (; r < n_rows; ++r) dot_rows_bf16_dp_avx512<1>(rows + r * ldw, ldw, xb, k, out + r);
}

// Slices of the batched bf16 and q8_0 tiles (detail::for_each_row_slice): about 1 KB of each row,
// taken when the vectors' bytes (2 per value: bf16, or q8 + 128 and the scale spread eight times)
// pass the budget. Measured on a Zen 5 VM, 2 threads, 16 matrices of 6.5 M values, batch 2 / 4 /
// 8 (ms, best of 7): bf16 (·, 1280) 5.3 / 5.2 / 7.6 whole rows against 5.2-5.5 / 5.2-7.1 /
// 8.4 sliced; bf16 (·, 5120) 6.6 / 6.4 / 11.4 whole, 4.4-4.8 / 4.8-5.3 / 6.7-7.1 sliced; q8_0
// (·, 1280) 2.6 / 3.5 / 5.6-6.0 whole, 2.7-4.5 / 3.5-5.5 / 7.4-7.7 sliced; q8_0 (·, 5120)
// 2.3-2.6 / 3.4-4.4 / 10.1-11.0 whole, 2.7-2.9 / 3.6-3.9 / 6.0-6.5 sliced.
constexpr int kBf16SliceColumns = 512;
constexpr int kQ8SliceBlocks = 32;
constexpr int64_t kBf16SliceBudget = 16 * 1024;
constexpr int64_t kQ8SliceBudget = 32 * 1024;

void dot_rows_bf16_dp_vectors(const Matrix& w, int64_t r0, int64_t n_rows, int n_vectors, const uint16_t* const* xb,
                              float* out, int64_t out_stride) {
  const int k = int(w.cols);
  const int64_t ldw = w.row_stride;
  const auto* rows = static_cast<const uint16_t*>(w.row(r0));
  const bool sliced = int64_t(n_vectors) * k * 2 > kBf16SliceBudget;
  for_each_row_slice(n_rows, k, sliced ? kBf16SliceColumns : k, [&](int64_t r, int p0, int p1, float* acc) {
    const uint16_t* row = rows + r * ldw;
    const uint16_t* ahead = sliced ? next_slice(row, p1, k, ldw) : row + 1024;  // whole rows: 2 KB along
    for_each_vector_tile<kVectorTileAvx512>(n_vectors, [&]<int S>(int s0) {
      dot_row_bf16_dp_vectors_avx512<S>(row, xb + s0, p0, p1, k, acc + 32 * s0, out + s0 * out_stride + r, out_stride,
                                        s0 == 0 ? ahead : nullptr);
    });
  });
}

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

namespace {

MM_TARGET_AVX2 void f16_from_f32_avx2(const float* src, int64_t n, uint16_t* dst) {
  int64_t i = 0;
  for (; i + 8 <= n; i += 8) {
    const __m128i h = _mm256_cvtps_ph(_mm256_loadu_ps(src + i), _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
    _mm_storeu_si128(reinterpret_cast<__m128i*>(dst + i), h);
  }
  for (; i < n; ++i) dst[i] = f32_to_f16(src[i]);
}

// The largest |x[i]| of a block of 32: std::max's rule and fmax's, a NaN never taken (max_ps
// returns its second operand when either is NaN).
MM_TARGET_AVX2 inline float block_amax_avx2(const float* x) {
  const __m256 sign = _mm256_set1_ps(-0.0f);
  __m256 m = _mm256_setzero_ps();
  for (int i = 0; i < kQ8Block; i += 8) m = _mm256_max_ps(_mm256_andnot_ps(sign, _mm256_loadu_ps(x + i)), m);
  __m128 h = _mm_max_ps(_mm256_castps256_ps128(m), _mm256_extractf128_ps(m, 1));
  h = _mm_max_ps(h, _mm_movehl_ps(h, h));
  return _mm_cvtss_f32(_mm_max_ss(h, _mm_movehdup_ps(h)));
}

// Four vectors of 8 int32 in [-128, 127] as 32 int8, in order.
MM_TARGET_AVX2 inline __m256i pack_int8_avx2(__m256i a0, __m256i a1, __m256i a2, __m256i a3) {
  const __m256i bytes = _mm256_packs_epi16(_mm256_packs_epi32(a0, a1), _mm256_packs_epi32(a2, a3));
  return _mm256_permutevar8x32_epi32(bytes, _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7));
}

// f32_to_dtype's q8_0 rule for one block, bit for bit: lround (half away from zero) as the
// truncation plus one step where the dropped part is at least a half (exact below 2^23); NaN
// gives 0, as glibc's lroundf cast to int8.
MM_TARGET_AVX2 void quantize_block_q8_0_avx2(const float* x, BlockQ8_0& out) {
  const float amax = block_amax_avx2(x);
  const float d = amax / 127.0f;
  const __m256 id = _mm256_set1_ps(d != 0.0f ? 1.0f / d : 0.0f);
  const __m256 sign = _mm256_set1_ps(-0.0f), half = _mm256_set1_ps(0.5f), one = _mm256_set1_ps(1.0f);
  __m256i q[4];
  for (int c = 0; c < 4; ++c) {
    const __m256 v = _mm256_mul_ps(_mm256_loadu_ps(x + 8 * c), id);
    const __m256 t = _mm256_round_ps(v, _MM_FROUND_TO_ZERO | _MM_FROUND_NO_EXC);
    const __m256 up = _mm256_cmp_ps(_mm256_andnot_ps(sign, _mm256_sub_ps(v, t)), half, _CMP_GE_OQ);
    const __m256 r = _mm256_add_ps(t, _mm256_and_ps(up, _mm256_or_ps(one, _mm256_and_ps(sign, v))));
    q[c] = _mm256_and_si256(_mm256_cvttps_epi32(r), _mm256_castps_si256(_mm256_cmp_ps(v, v, _CMP_ORD_Q)));
  }
  out.d = f32_to_f16(d);
  _mm256_storeu_si256(reinterpret_cast<__m256i*>(out.qs), pack_int8_avx2(q[0], q[1], q[2], q[3]));
}

// quantize_q8_activation_into's rule for one block of finite values, bit for bit: q =
// clamp(nearbyint(x / d)) (round_ps to nearest even, as nearbyint in the default rounding mode),
// stored as q + offset (offset 128: q ^ 0x80).
MM_TARGET_AVX2 float quantize_block_q8_avx2(const float* x, uint8_t offset, uint8_t* q) {
  const float db = block_amax_avx2(x) / 127.0f;
  const __m256 inv = _mm256_set1_ps(db != 0.0f ? 1.0f / db : 0.0f);
  const __m256 lo = _mm256_set1_ps(-127.0f), hi = _mm256_set1_ps(127.0f);
  __m256i v[4];
  for (int c = 0; c < 4; ++c) {
    const __m256 r = _mm256_round_ps(_mm256_mul_ps(_mm256_loadu_ps(x + 8 * c), inv),
                                     _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
    v[c] = _mm256_cvttps_epi32(_mm256_min_ps(_mm256_max_ps(r, lo), hi));
  }
  const __m256i packed = pack_int8_avx2(v[0], v[1], v[2], v[3]);
  _mm256_storeu_si256(reinterpret_cast<__m256i*>(q), _mm256_xor_si256(packed, _mm256_set1_epi8(char(offset))));
  return db;
}

// Floats rounded up to a 64-byte line.
size_t whole_lines(size_t floats) { return (floats + 15) & ~size_t(15); }

}  // namespace

size_t q8_activation_floats(int k) {
  // The scales, the 8-bit values (k bytes) and, for VNNI, the scales eight times each, each part
  // starting on a 64-byte line, as does the next vector's buffer in a batch: the 512-bit loads of
  // a pair of blocks never straddle two lines.
  const size_t nb = size_t(k / kQ8Block);
  return whole_lines(nb) + whole_lines(size_t(k) / 4) + whole_lines(8 * nb);
}

Q8Activation quantize_q8_activation_into(const float* x, int k, float* buf) {
  const int nb = k / kQ8Block;
  const Isa isa = active_isa();
  const bool vnni = isa == Isa::avx512_bf16;
  float* d = buf;
  auto* q = reinterpret_cast<uint8_t*>(buf + whole_lines(size_t(nb)));
  float* d8 = buf + whole_lines(size_t(nb)) + whole_lines(size_t(k) / 4);
  const uint8_t offset = vnni ? 128 : 0;  // q + 128 wraps to the bits of the int8 q when offset is 0
  const bool vector = isa != Isa::portable;
  for (int b = 0; b < nb; ++b) {
    const float* xb = x + b * kQ8Block;
    uint8_t* qb = q + b * kQ8Block;
    if (vector) {
      d[b] = quantize_block_q8_avx2(xb, offset, qb);
    } else {
      float amax = 0.0f;
      for (int i = 0; i < kQ8Block; ++i) amax = std::max(amax, std::fabs(xb[i]));
      d[b] = amax / 127.0f;
      const float inv = d[b] != 0.0f ? 1.0f / d[b] : 0.0f;
      for (int i = 0; i < kQ8Block; ++i) {
        const int v = int(std::clamp(std::nearbyint(xb[i] * inv), -127.0f, 127.0f));
        qb[i] = static_cast<uint8_t>(v + offset);
      }
    }
    if (vnni) std::fill(d8 + 8 * b, d8 + 8 * b + 8, d[b]);
  }
  if (vnni) return {d, nullptr, q, d8, nb};
  return {d, reinterpret_cast<const int8_t*>(q), nullptr, nullptr, nb};
}

Q8Activation quantize_q8_activation(const float* x, int k, int slot) {
  return quantize_q8_activation_into(x, k, thread_scratch(slot, q8_activation_floats(k)));
}

void dot_rows_q8(const Matrix& w, int64_t r0, int64_t n_rows, const Q8Activation& x, float* out) {
  const Isa isa = active_isa();
  int64_t r = 0;
  if (isa == Isa::avx512_bf16 && x.n_blocks <= kShortQ8Blocks) {
    const int64_t ldw = w.row_stride / kQ8Block;
    for (; r + 4 <= n_rows; r += 4) {
      dot_four_short_rows_q8_vnni(static_cast<const BlockQ8_0*>(w.row(r0 + r)), ldw, x, out + r);
    }
  }
  for (; r < n_rows; ++r) {
    const auto* row = static_cast<const BlockQ8_0*>(w.row(r0 + r));
    if (isa == Isa::avx512_bf16) {
      dot_q8_vectors_vnni<1>(row, &x, 0, x.n_blocks, nullptr, out + r, 0, row + kQ8VnniPrefetchBlocks);
    } else {
      out[r] = isa != Isa::portable ? dot_q8_avx2(row, x) : dot_q8_portable(row, x);
    }
  }
}

void dot_rows_q8_vectors(const Matrix& w, int64_t r0, int64_t n_rows, int n_vectors, const Q8Activation* x,
                         float* out, int64_t out_stride) {
  const Isa isa = active_isa();
  const auto* rows = static_cast<const BlockQ8_0*>(w.row(r0));
  const int64_t ldw = w.row_stride / kQ8Block;  // blocks
  if (isa == Isa::avx512_bf16) {
    const int nb = x[0].n_blocks;
    const bool sliced = int64_t(n_vectors) * w.cols * 2 > kQ8SliceBudget;
    for_each_row_slice(n_rows, nb, sliced ? kQ8SliceBlocks : nb, [&](int64_t r, int b0, int b1, float* acc) {
      const BlockQ8_0* row = rows + r * ldw;
      const BlockQ8_0* ahead = sliced ? next_slice(row, b1, nb, ldw) : row + kQ8VnniPrefetchBlocks;
      for_each_vector_tile<kVectorTileAvx512>(n_vectors, [&]<int S>(int s0) {
        dot_q8_vectors_vnni<S>(row, x + s0, b0, b1, acc + 32 * s0, out + s0 * out_stride + r, out_stride, ahead);
      });
    });
    return;
  }
  for (int64_t r = 0; r < n_rows; ++r) {
    const BlockQ8_0* row = rows + r * ldw;
    if (isa == Isa::portable) {
      for (int s = 0; s < n_vectors; ++s) out[s * out_stride + r] = dot_q8_portable(row, x[s]);
    } else {
      for_each_vector_tile<kVectorTile>(n_vectors, [&]<int S>(int s0) {
        dot_q8_vectors_avx2<S>(row, x + s0, out + s0 * out_stride + r, out_stride);
      });
    }
  }
}

}  // namespace detail

void row_to_f32(const Matrix& w, int64_t r, float* out) { detail::row_to_f32(w.dtype, w.row(r), 0, w.cols, out); }

void row_from_f32(DType dtype, const float* src, int64_t n, void* dst) {
  if (active_isa() == Isa::portable || (dtype != DType::f16 && dtype != DType::q8_0)) {
    f32_to_dtype(dtype, src, n, dst);
  } else if (dtype == DType::f16) {
    detail::f16_from_f32_avx2(src, n, static_cast<uint16_t*>(dst));
  } else {
    auto* blocks = static_cast<unsigned char*>(dst);  // any alignment: BlockQ8_0 is 34 bytes
    for (int64_t b = 0; b < n / kQ8Block; ++b) {
      BlockQ8_0 block;
      detail::quantize_block_q8_0_avx2(src + b * kQ8Block, block);
      std::memcpy(blocks + b * kQ8BlockBytes, &block, kQ8BlockBytes);
    }
  }
}

}  // namespace mm::kernels
