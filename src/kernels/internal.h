// Shared by the kernel translation units only: ISA dispatch, aligned thread-local scratch and
// the vectorised exp used by softmax/SiLU.
#pragma once

// GCC 12's AVX-512 headers trip -Wmaybe-uninitialized on their own "undefined" vectors
// (GCC bug 105593); the warnings point into the header, so silence them for the header only.
// (clang has neither the bug nor the warning group.)
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wuninitialized"
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include <immintrin.h>
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

#include <cstddef>
#include <cstdint>
#include <type_traits>
#include <utility>

#include "meshmosaic/kernels/kernels.h"

#define MM_TARGET_AVX512 __attribute__((target("avx512f,avx512vl,avx512dq,fma")))
#define MM_TARGET_AVX2 __attribute__((target("avx2,fma,f16c")))
#define MM_TARGET_AVX512_BF16 \
  __attribute__((target("avx512f,avx512vl,avx512dq,avx512bw,avx512vnni,avx512bf16,fma,f16c")))

namespace mm::kernels::detail {

// A per-thread, 64-byte aligned buffer that only grows: `slot` picks one of a few independent
// buffers. Allocation happens on first use (and when a larger size is asked), never per call.
float* thread_scratch(int slot, size_t n_floats);

// Even split of [0, n) into `parts` contiguous ranges, rounded to multiples of `unit`.
inline void split_range(int64_t n, int parts, int part, int64_t unit, int64_t* begin, int64_t* end) {
  const int64_t n_units = (n + unit - 1) / unit;
  const int64_t b = n_units * part / parts;
  const int64_t e = n_units * (part + 1) / parts;
  *begin = b * unit < n ? b * unit : n;
  *end = e * unit < n ? e * unit : n;
}

// exp(x) for 16 floats: range reduction by ln 2 and a degree-6 polynomial, 2^n by scalef.
// x is clamped to [-87.3, 88.7]; callers never pass masked (-inf) entries.
MM_TARGET_AVX512 inline __m512 exp512(__m512 x) {
  x = _mm512_min_ps(_mm512_max_ps(x, _mm512_set1_ps(-87.33654f)), _mm512_set1_ps(88.72283f));
  const __m512 n = _mm512_roundscale_ps(_mm512_mul_ps(x, _mm512_set1_ps(1.44269504088896341f)),
                                        _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  __m512 r = _mm512_fnmadd_ps(n, _mm512_set1_ps(0.693359375f), x);
  r = _mm512_fnmadd_ps(n, _mm512_set1_ps(-2.12194440e-4f), r);
  __m512 p = _mm512_set1_ps(1.9875691500e-4f);
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.3981999507e-3f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(8.3334519073e-3f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(4.1665795894e-2f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.6666665459e-1f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(5.0000001201e-1f));
  const __m512 r2 = _mm512_mul_ps(r, r);
  p = _mm512_fmadd_ps(p, r2, _mm512_add_ps(r, _mm512_set1_ps(1.0f)));
  return _mm512_scalef_ps(p, n);
}

MM_TARGET_AVX2 inline __m256 exp256(__m256 x) {
  x = _mm256_min_ps(_mm256_max_ps(x, _mm256_set1_ps(-87.33654f)), _mm256_set1_ps(88.72283f));
  const __m256 n = _mm256_round_ps(_mm256_mul_ps(x, _mm256_set1_ps(1.44269504088896341f)),
                                   _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  __m256 r = _mm256_fnmadd_ps(n, _mm256_set1_ps(0.693359375f), x);
  r = _mm256_fnmadd_ps(n, _mm256_set1_ps(-2.12194440e-4f), r);
  __m256 p = _mm256_set1_ps(1.9875691500e-4f);
  p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(1.3981999507e-3f));
  p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(8.3334519073e-3f));
  p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(4.1665795894e-2f));
  p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(1.6666665459e-1f));
  p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(5.0000001201e-1f));
  const __m256 r2 = _mm256_mul_ps(r, r);
  p = _mm256_fmadd_ps(p, r2, _mm256_add_ps(r, _mm256_set1_ps(1.0f)));
  // 2^n through the exponent bits; n is in [-126, 128] after the clamp.
  const __m256i e = _mm256_slli_epi32(_mm256_add_epi32(_mm256_cvtps_epi32(n), _mm256_set1_epi32(126)), 23);
  return _mm256_mul_ps(_mm256_mul_ps(p, _mm256_castsi256_ps(e)), _mm256_set1_ps(2.0f));
}

MM_TARGET_AVX2 inline float hsum256(__m256 v) {
  const __m128 lo = _mm256_castps256_ps128(v);
  const __m128 hi = _mm256_extractf128_ps(v, 1);
  __m128 s = _mm_add_ps(lo, hi);
  s = _mm_add_ps(s, _mm_movehl_ps(s, s));
  s = _mm_add_ss(s, _mm_movehdup_ps(s));
  return _mm_cvtss_f32(s);
}

// out[r] = w(r, :) · x for r < n_rows (w row stride ldw); per-row summation order fixed.
void dot_rows(const float* w, int64_t ldw, const float* x, int k, int64_t n_rows, float* out);

// An activation vector quantized for q8_0 products: block b holds d[b] · q[32b … 32b + 31], in
// the form the active ISA's kernels read (the other pointers are null).
struct Q8Activation {
  const float* d = nullptr;    // (n_blocks)
  const int8_t* qs = nullptr;  // (n_blocks · 32), 64-byte aligned: q (AVX2, portable)
  const uint8_t* qu = nullptr; // (n_blocks · 32), 64-byte aligned: q + 128 (VNNI's unsigned operand)
  const float* d8 = nullptr;   // (n_blocks, 8): each d[b] eight times, for two blocks per 512-bit step (VNNI)
  int n_blocks = 0;
};
// Quantizes x (k values, k a multiple of 32) into the calling thread's scratch slot `slot`:
// per block d = max|x| / 127 and q = round-to-nearest-even(x / d) (0 for an all-zero block).
Q8Activation quantize_q8_activation(const float* x, int k, int slot);
// The same into buf: q8_activation_floats(k) floats (a multiple of 16), 64-byte aligned.
size_t q8_activation_floats(int k);
Q8Activation quantize_q8_activation_into(const float* x, int k, float* buf);

// q8_0 rows [r0, r0 + n_rows) of w times the quantized x.
void dot_rows_q8(const Matrix& w, int64_t r0, int64_t n_rows, const Q8Activation& x, float* out);

// Vectors per register tile of the batched products: each row of w is loaded once per tile.
// AVX2's 16 registers hold the accumulators of four vectors; AVX-512's 32 those of eight.
constexpr int kVectorTile = 4;
constexpr int kVectorTileAvx512 = 8;

// fn.template operator()<S>(s0) for the tiles [s0, s0 + S) of n_vectors, S ≤ Max each.
template <int Max, class Fn>
inline void for_each_vector_tile(int n_vectors, Fn&& fn) {
  for (int s0 = 0; s0 < n_vectors; s0 += Max) {
    const int n = n_vectors - s0 < Max ? n_vectors - s0 : Max;
    [&]<int... I>(std::integer_sequence<int, I...>) {
      (void)((n == I + 1 && (fn.template operator()<I + 1>(s0), true)) || ...);  // the one I + 1 == n
    }(std::make_integer_sequence<int, Max>{});
  }
}

// Rows [r0, r0 + n_rows) of the f32 or f16 w times each of the n_vectors x: out[s · out_stride
// + r], each value what dot_rows gives for that row and vector (n_vectors ≤ kMaxPassVectors).
void dot_rows_vectors(const Matrix& w, int64_t r0, int64_t n_rows, int n_vectors, const float* const* x, float* out,
                      int64_t out_stride);

// Vectors one pass of a batched product over the weight serves; a larger batch takes several.
constexpr int kMaxPassVectors = 16;

// The batched tiles (AVX-512; AVX2's f32, f16 and bf16 ones) read rows in slices, kSliceRows
// rows in turn, when the vectors of whole rows (8 × 5 KB of f32 at 1280 columns, 8 × 10 KB of
// q8 at 5120) would not stay in L1 beside the streaming weight (they were read from L2 for every
// row): then the vectors' slices stay there and serve eight rows. A slice carries each (row,
// vector)'s accumulators to the next in acc (32 floats a vector, 64-byte aligned): a register
// holds the same value in memory, so a row cut in slices sums exactly as the whole row.
constexpr int64_t kSliceRows = 8;

// What a sliced tile of row `row` (slice ending at p1 of k, rows ldw apart) reads ahead: the
// row's next slice, or from its last one the row kSliceRows further on (the next block's).
template <class T>
inline const T* next_slice(const T* row, int p1, int k, int64_t ldw) {
  return p1 < k ? row + p1 : row + kSliceRows * ldw;
}

// tile(r, p0, p1, acc) for the rows [0, n_rows), a block of kSliceRows at a time, each block
// over columns [0, k) in slices of `slice`: acc is row r's, the same for all its slices.
template <class Tile>
inline void for_each_row_slice(int64_t n_rows, int k, int slice, Tile&& tile) {
  alignas(64) float acc[kSliceRows][kMaxPassVectors * 32];
  for (int64_t r0 = 0; r0 < n_rows; r0 += kSliceRows) {
    const int64_t r1 = n_rows < r0 + kSliceRows ? n_rows : r0 + kSliceRows;
    for (int p0 = 0; p0 < k; p0 += slice) {
      const int p1 = k < p0 + slice ? k : p0 + slice;
      for (int64_t r = r0; r < r1; ++r) tile(r, p0, p1, acc[r - r0]);
    }
  }
}

// Rows [r0, r0 + n_rows) of the q8_0 w times each of the n_vectors quantized x: out[s · out_stride
// + r], each value what dot_rows_q8 gives for that row and vector.
void dot_rows_q8_vectors(const Matrix& w, int64_t r0, int64_t n_rows, int n_vectors, const Q8Activation* x,
                         float* out, int64_t out_stride);

// x rounded to bf16 for vdpbf16ps: round to nearest even, subnormals to zero (the instruction
// reads them as zero), zeros past k up to a multiple of 32; bf16_activation_floats(k) floats of
// buf, 64-byte aligned. Only on Isa::avx512_bf16.
size_t bf16_activation_floats(int k);
const uint16_t* round_bf16_activation_into(const float* x, int k, float* buf);

// bf16 rows [r0, r0 + n_rows) of w times xb (x rounded as above) with vdpbf16ps: per row two
// accumulators over alternate 32-value steps, the last step masked. One vector, or n_vectors
// into out[s · out_stride + r], each value what the one-vector form gives.
void dot_rows_bf16_dp(const Matrix& w, int64_t r0, int64_t n_rows, const uint16_t* xb, float* out);
void dot_rows_bf16_dp_vectors(const Matrix& w, int64_t r0, int64_t n_rows, int n_vectors, const uint16_t* const* xb,
                              float* out, int64_t out_stride);

// x as the products of one weight read it, prepared once per product (on the calling thread):
// quantized for q8_0 weights, rounded to bf16 for bf16 weights on avx512_bf16, else nothing.
struct PreparedActivation {
  Q8Activation q8;
  const uint16_t* bf16 = nullptr;
};

// Rows [r0, r0 + n_rows) of w times x into out, in w's dtype (f32, f16, bf16: the f32 order of
// dot_rows, or vdpbf16ps on xp.bf16 when it is set; q8_0: against xp.q8, which must be x
// quantized).
void dot_rows(const Matrix& w, int64_t r0, int64_t n_rows, const float* x, const PreparedActivation& xp, float* out);

// n values of a row of `dtype` starting at element `first` (for q8_0, first and n multiples of
// 32) converted to f32: exact, as dtype_to_f32.
void row_to_f32(DType dtype, const void* row, int64_t first, int64_t n, float* out);

// Element types of the typed kernels, widened in registers: every type yields the f32 values of
// its elements, so a product in any of them sums exactly what the f32 product of the widened
// matrix sums, in the same order. Scalar steps in those kernels are explicit fma: left to the
// compiler, a product and its sum are fused in one instantiation and not in another.
struct F32 {
  using T = float;
  MM_TARGET_AVX512 static __m512 load16(const T* p) { return _mm512_loadu_ps(p); }
  MM_TARGET_AVX2 static __m256 load8(const T* p) { return _mm256_loadu_ps(p); }
  static float scalar(const T* p) { return *p; }
};
struct F16 {
  using T = uint16_t;
  MM_TARGET_AVX512 static __m512 load16(const T* p) {
    return _mm512_cvtph_ps(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(p)));
  }
  MM_TARGET_AVX2 static __m256 load8(const T* p) {
    return _mm256_cvtph_ps(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p)));
  }
  static float scalar(const T* p) { return f16_to_f32(*p); }
};
struct BF16 {
  using T = uint16_t;
  MM_TARGET_AVX512 static __m512 load16(const T* p) {
    const __m512i h = _mm512_cvtepu16_epi32(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(p)));
    return _mm512_castsi512_ps(_mm512_slli_epi32(h, 16));
  }
  MM_TARGET_AVX2 static __m256 load8(const T* p) {
    const __m256i h = _mm256_cvtepu16_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p)));
    return _mm256_castsi256_ps(_mm256_slli_epi32(h, 16));
  }
  static float scalar(const T* p) { return bf16_to_f32(*p); }
};

// The last n < 16 elements at p, zeros past them.
template <class E>
MM_TARGET_AVX512 inline __m512 load_tail16(const typename E::T* p, int n, __mmask16 mask) {
  if constexpr (std::is_same_v<E, F32>) {
    return _mm512_maskz_loadu_ps(mask, p);
  } else {
    alignas(64) float buf[16] = {};
    for (int i = 0; i < n; ++i) buf[i] = E::scalar(p + i);
    return _mm512_load_ps(buf);
  }
}

// Scalar exp with the same accuracy class, for the portable path and for loose ends.
float exp_scalar(float x);

}  // namespace mm::kernels::detail
