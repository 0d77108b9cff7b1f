// The memory-bound matrix-vector products of decoding: one vector (matvec) or several that share
// each read of the weight (matvec_batch), with the same arithmetic per row and vector.
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <array>

#include "internal.h"

namespace mm::kernels {

using detail::BF16;
using detail::F16;
using detail::F32;
using detail::load_tail16;
using detail::kMaxPassVectors;
using detail::thread_scratch;

namespace {

enum ScratchSlotId { kSlotActivation = 3 };

// R dot products w(r, :) · x. Per row: two accumulators over 32-wide steps, then a 16-wide step,
// then a masked tail; the order is the same for every R (so results do not depend on R).
// With PF, `ahead` (the same rows some way further down, or further along) is prefetched as w is read.
template <class E, int R, bool PF>
MM_TARGET_AVX512 inline void dot_rows_avx512(const typename E::T* w, int64_t ldw, const typename E::T* ahead,
                                             const float* x, int k, float* out) {
  __m512 acc0[R], acc1[R];
  for (int r = 0; r < R; ++r) {
    acc0[r] = _mm512_setzero_ps();
    acc1[r] = _mm512_setzero_ps();
  }
  constexpr int kLine = 64 / sizeof(typename E::T);  // elements per cache line
  int p = 0;
  for (; p + 32 <= k; p += 32) {
    const __m512 x0 = _mm512_loadu_ps(x + p);
    const __m512 x1 = _mm512_loadu_ps(x + p + 16);
    for (int r = 0; r < R; ++r) {
      if constexpr (PF) {
        for (int q = 0; q < 32; q += kLine) _mm_prefetch(reinterpret_cast<const char*>(ahead + r * ldw + p + q), _MM_HINT_T0);
      }
      acc0[r] = _mm512_fmadd_ps(E::load16(w + r * ldw + p), x0, acc0[r]);
      acc1[r] = _mm512_fmadd_ps(E::load16(w + r * ldw + p + 16), x1, acc1[r]);
    }
  }
  if (p + 16 <= k) {
    const __m512 x0 = _mm512_loadu_ps(x + p);
    for (int r = 0; r < R; ++r) acc0[r] = _mm512_fmadd_ps(E::load16(w + r * ldw + p), x0, acc0[r]);
    p += 16;
  }
  if (p < k) {
    const __mmask16 mask = static_cast<__mmask16>((1u << (k - p)) - 1u);
    const __m512 x1 = _mm512_maskz_loadu_ps(mask, x + p);
    for (int r = 0; r < R; ++r) {
      acc1[r] = _mm512_fmadd_ps(load_tail16<E>(w + r * ldw + p, k - p, mask), x1, acc1[r]);
    }
  }
  for (int r = 0; r < R; ++r) out[r] = _mm512_reduce_add_ps(_mm512_add_ps(acc0[r], acc1[r]));
}

template <class E, int R, bool PF>
MM_TARGET_AVX2 inline void dot_rows_avx2(const typename E::T* w, int64_t ldw, const typename E::T* ahead,
                                         const float* x, int k, float* out) {
  __m256 acc0[R], acc1[R];
  for (int r = 0; r < R; ++r) {
    acc0[r] = _mm256_setzero_ps();
    acc1[r] = _mm256_setzero_ps();
  }
  int p = 0;
  for (; p + 16 <= k; p += 16) {
    const __m256 x0 = _mm256_loadu_ps(x + p);
    const __m256 x1 = _mm256_loadu_ps(x + p + 8);
    for (int r = 0; r < R; ++r) {
      // 16 elements are one line of f32, half a line of f16 / bf16: one prefetch covers them.
      if constexpr (PF) _mm_prefetch(reinterpret_cast<const char*>(ahead + r * ldw + p), _MM_HINT_T0);
      acc0[r] = _mm256_fmadd_ps(E::load8(w + r * ldw + p), x0, acc0[r]);
      acc1[r] = _mm256_fmadd_ps(E::load8(w + r * ldw + p + 8), x1, acc1[r]);
    }
  }
  for (int r = 0; r < R; ++r) {
    float s = detail::hsum256(_mm256_add_ps(acc0[r], acc1[r]));
    for (int q = p; q < k; ++q) s = std::fma(E::scalar(w + r * ldw + q), x[q], s);
    out[r] = s;
  }
}

template <class E, int R>
inline void dot_rows_portable(const typename E::T* w, int64_t ldw, const float* x, int k, float* out) {
  for (int r = 0; r < R; ++r) {
    float s0 = 0.0f, s1 = 0.0f, s2 = 0.0f, s3 = 0.0f;
    const typename E::T* wr = w + r * ldw;
    int p = 0;
    for (; p + 4 <= k; p += 4) {
      s0 = std::fma(E::scalar(wr + p), x[p], s0);
      s1 = std::fma(E::scalar(wr + p + 1), x[p + 1], s1);
      s2 = std::fma(E::scalar(wr + p + 2), x[p + 2], s2);
      s3 = std::fma(E::scalar(wr + p + 3), x[p + 3], s3);
    }
    for (; p < k; ++p) s0 = std::fma(E::scalar(wr + p), x[p], s0);
    out[r] = (s0 + s1) + (s2 + s3);
  }
}

// The batched tiles: one row of w against S vectors, the row loaded once per step for all of
// them. Per vector, the operations (and their order) of dot_rows_avx512 / dot_rows_avx2 /
// dot_rows_portable for that row: each result equals the single product's bit for bit.
//
// A tile runs over columns [p0, p1) of the row (p0 a multiple of 32; p1 a multiple of
// 32, or k): a slice starting past 0 takes the accumulators from `acc` (S, 2, 16), one ending
// before k leaves them there, the one ending at k sums them into out (detail::for_each_row_slice).
// `ahead`, when set, is prefetched along with the slice (the same offsets from it).
template <class E, int S>
MM_TARGET_AVX512 inline void dot_row_vectors_avx512(const typename E::T* w, const float* const* x, int p0, int p1, int k,
                                                    float* acc, float* out, int64_t out_stride,
                                                    const typename E::T* ahead) {
  __m512 acc0[S], acc1[S];
  for (int s = 0; s < S; ++s) {
    acc0[s] = p0 == 0 ? _mm512_setzero_ps() : _mm512_load_ps(acc + 32 * s);
    acc1[s] = p0 == 0 ? _mm512_setzero_ps() : _mm512_load_ps(acc + 32 * s + 16);
  }
  constexpr int kLine = 64 / sizeof(typename E::T);  // elements per cache line
  int p = p0;
  for (; p + 32 <= p1; p += 32) {
    if (ahead) {
      for (int q = 0; q < 32; q += kLine) _mm_prefetch(reinterpret_cast<const char*>(ahead + (p - p0) + q), _MM_HINT_T0);
    }
    const __m512 w0 = E::load16(w + p), w1 = E::load16(w + p + 16);
    for (int s = 0; s < S; ++s) {
      acc0[s] = _mm512_fmadd_ps(w0, _mm512_loadu_ps(x[s] + p), acc0[s]);
      acc1[s] = _mm512_fmadd_ps(w1, _mm512_loadu_ps(x[s] + p + 16), acc1[s]);
    }
  }
  if (p1 < k) {
    for (int s = 0; s < S; ++s) {
      _mm512_store_ps(acc + 32 * s, acc0[s]);
      _mm512_store_ps(acc + 32 * s + 16, acc1[s]);
    }
    return;
  }
  if (p + 16 <= k) {
    const __m512 w0 = E::load16(w + p);
    for (int s = 0; s < S; ++s) acc0[s] = _mm512_fmadd_ps(w0, _mm512_loadu_ps(x[s] + p), acc0[s]);
    p += 16;
  }
  if (p < k) {
    const __mmask16 mask = static_cast<__mmask16>((1u << (k - p)) - 1u);
    const __m512 w1 = load_tail16<E>(w + p, k - p, mask);
    for (int s = 0; s < S; ++s) acc1[s] = _mm512_fmadd_ps(w1, _mm512_maskz_loadu_ps(mask, x[s] + p), acc1[s]);
  }
  for (int s = 0; s < S; ++s) out[s * out_stride] = _mm512_reduce_add_ps(_mm512_add_ps(acc0[s], acc1[s]));
}

// The AVX2 tile, over columns [p0, p1) as the AVX-512 one (p1 a multiple of 16, or k).
template <class E, int S>
MM_TARGET_AVX2 inline void dot_row_vectors_avx2(const typename E::T* w, const float* const* x, int p0, int p1, int k,
                                                float* acc, float* out, int64_t out_stride, const typename E::T* ahead) {
  __m256 acc0[S], acc1[S];
  for (int s = 0; s < S; ++s) {
    acc0[s] = p0 == 0 ? _mm256_setzero_ps() : _mm256_load_ps(acc + 32 * s);
    acc1[s] = p0 == 0 ? _mm256_setzero_ps() : _mm256_load_ps(acc + 32 * s + 8);
  }
  int p = p0;
  for (; p + 16 <= p1; p += 16) {
    // 16 elements are one line of f32, half a line of f16 / bf16: one prefetch covers them.
    if (ahead) _mm_prefetch(reinterpret_cast<const char*>(ahead + (p - p0)), _MM_HINT_T0);
    const __m256 w0 = E::load8(w + p), w1 = E::load8(w + p + 8);
    for (int s = 0; s < S; ++s) {
      acc0[s] = _mm256_fmadd_ps(w0, _mm256_loadu_ps(x[s] + p), acc0[s]);
      acc1[s] = _mm256_fmadd_ps(w1, _mm256_loadu_ps(x[s] + p + 8), acc1[s]);
    }
  }
  if (p1 < k) {
    for (int s = 0; s < S; ++s) {
      _mm256_store_ps(acc + 32 * s, acc0[s]);
      _mm256_store_ps(acc + 32 * s + 8, acc1[s]);
    }
    return;
  }
  for (int s = 0; s < S; ++s) {
    float v = detail::hsum256(_mm256_add_ps(acc0[s], acc1[s]));
    for (int q = p; q < k; ++q) v = std::fma(E::scalar(w + q), x[s][q], v);
    out[s * out_stride] = v;
  }
}

// Rows shorter than this (attention heads: keys of 64-128 values) are read one at a time with
// software prefetch, because the hardware prefetchers alone keep too few lines in flight; longer
// rows (weights) four at a time, where they keep up. Measured with 2 threads, in one process, best
// of 10 against the best bandwidth pass: a DeepMesh-sized level-0 single-query attention 51-60 GB/s
// this way against 48-50 GB/s with four rows and no prefetch; a (5120, 1280) matrix-vector product
// ~55 GB/s four rows at a time against ~48 GB/s one row with prefetch.
constexpr int kShortRow = 512;
constexpr int64_t kPrefetchBytes = 2048;  // how far ahead of the row being read
constexpr int64_t kHalfRowPrefetchBytes = 1024;

// Rows per call of the row kernels in the matrix-vector products (the size of their stack
// buffers of results).
constexpr int64_t kMatvecChunk = 64;
// Rows per task handed out to a thread: whole chunks, about a sixteenth of the matrix and at most
// 512 rows. Longer runs of contiguous rows per thread keep the prefetchers streaming: measured on a
// Zen 5 VM, 2 threads, 16 (5120, 1280) products, q8_0 2.44-2.63 ms with 64-row tasks, 2.13-2.21
// with 256, 1.95-2.17 with 512; f32 8.56-8.70 against 8.02-8.35 ms; in the decoder, q8_0 best
// rounds 94-104 tokens/s against 90-96. A matrix of 1280 rows still has ten tasks to balance over
// the threads. The row kernels see the same 64-row chunks whatever the task: the bits do not change.
constexpr int64_t kMaxTaskRows = 512;
int64_t task_rows(int64_t n) {
  const int64_t chunks = (n / 16 + kMatvecChunk - 1) / kMatvecChunk;
  return std::clamp<int64_t>(chunks * kMatvecChunk, kMatvecChunk, kMaxTaskRows);
}

// chunk(r0, r1) for the chunks of rows [0, n), tasks of task_rows(n) handed out dynamically to
// up to n_threads threads.
template <class Chunk>
void for_each_chunk(int64_t n, int n_threads, Chunk&& chunk) {
  const int64_t task = task_rows(n);
  const int64_t n_tasks = (n + task - 1) / task;
  const int nt = int(std::max<int64_t>(1, std::min<int64_t>(n_threads, n_tasks)));
#pragma omp parallel for num_threads(nt) schedule(dynamic, 1) if (nt > 1)
  for (int64_t t = 0; t < n_tasks; ++t) {
    const int64_t end = std::min(n, (t + 1) * task);
    for (int64_t r0 = t * task; r0 < end; r0 += kMatvecChunk) chunk(r0, std::min(end, r0 + kMatvecChunk));
  }
}

// Below this size a parallel region costs more than it saves: run on the calling thread.
constexpr int64_t kMinParallelMatvec = 16 * 1024;  // n·k

// Rows [0, n_rows) of w · x into out[0..n_rows). Prefetches may run past the last row: they
// never fault.
template <class E>
void dot_rows_typed(const typename E::T* w, int64_t ldw, const float* x, int k, int64_t n_rows, float* out) {
  const Isa isa = active_isa();
  const int64_t row_bytes = int64_t(sizeof(typename E::T)) * std::max(k, 1);
  // Short rows: prefetch the rows some way down. Long f16 / bf16 rows: one at a time with a
  // prefetch kHalfRowPrefetchBytes ahead in the row (measured on one Zen 2 core, (5120, 1280) f16:
  // 13.5-14 GB/s this way, 11 GB/s four rows at a time without). Long f32 rows: four at a time.
  // With AVX-512 (measured on a Zen 5 VM, 2 threads), one row's two FMA chains are latency-bound:
  // long half rows go four at a time, each with that prefetch (0.68 of the read bandwidth against
  // 0.63 one at a time and 0.56 four at a time without).
  const bool one_row = k < kShortRow || !std::is_same_v<E, F32>;
  const int64_t ahead = k < kShortRow ? std::max<int64_t>(1, kPrefetchBytes / row_bytes) * ldw
                                      : kHalfRowPrefetchBytes / int64_t(sizeof(typename E::T));
  int64_t r = 0;
  if (has_avx512(isa)) {
    if (k < kShortRow) {
      for (; r < n_rows; ++r) dot_rows_avx512<E, 1, true>(w + r * ldw, ldw, w + r * ldw + ahead, x, k, out + r);
    }
    if (!std::is_same_v<E, F32>) {
      for (; r + 4 <= n_rows; r += 4) dot_rows_avx512<E, 4, true>(w + r * ldw, ldw, w + r * ldw + ahead, x, k, out + r);
    }
    for (; r + 4 <= n_rows; r += 4) dot_rows_avx512<E, 4, false>(w + r * ldw, ldw, nullptr, x, k, out + r);
    for (; r < n_rows; ++r) dot_rows_avx512<E, 1, false>(w + r * ldw, ldw, nullptr, x, k, out + r);
  } else if (isa == Isa::avx2) {
    if (one_row) {
      for (; r < n_rows; ++r) dot_rows_avx2<E, 1, true>(w + r * ldw, ldw, w + r * ldw + ahead, x, k, out + r);
    }
    for (; r + 4 <= n_rows; r += 4) dot_rows_avx2<E, 4, false>(w + r * ldw, ldw, nullptr, x, k, out + r);
    for (; r < n_rows; ++r) dot_rows_avx2<E, 1, false>(w + r * ldw, ldw, nullptr, x, k, out + r);
  } else {
    for (; r + 4 <= n_rows; r += 4) dot_rows_portable<E, 4>(w + r * ldw, ldw, x, k, out + r);
    for (; r < n_rows; ++r) dot_rows_portable<E, 1>(w + r * ldw, ldw, x, k, out + r);
  }
}

// The first tile of a row prefetches this far ahead in it (rows read whole): measured with 2 threads on a Zen 5 VM
// (bench_kernels, three alternating runs), f32 at batch 2 1.40-1.44x batch 1 against 1.13-1.35x
// without, f16 at batch 8 3.16-3.44x against 2.24-2.45x; q8_0 unchanged (its tiles prefetch).
constexpr int64_t kTileAheadBytes = 2048;

// Columns of a slice of the tiles (detail::for_each_row_slice), also their prefetch
// distance, taken when the vectors' bytes pass the budget. Measured on a Zen 5 VM, 2 threads,
// bench_kernels, f32 vectors/s at batch 8 against batch 1: 4.58-5.36x with 256 columns × 8 rows
// against 3.72x unsliced, 3.57-3.84x with 512 or 1024 × 4, 3.85x with 384 × 8, 4.40-4.63x with
// 128 × 8 or 16; in the decoder, batch 8 of the DeepMesh-shaped f32 model 131.9 tokens/s
// against 81.4. Sliced rows were faster at every batch of two or more f32 vectors of 1280 or
// 5120 columns (16 matrices of 6.5 M values, batch 2 / 4: 8.4-8.9 / 9.6-9.8 ms against 10.4 /
// 11.9-12.7 ms whole).
constexpr int kSliceColumns = 256;
constexpr int64_t kSliceBudget = 8 * 1024;
// AVX2's four-vector tiles, measured on the same machine with the AVX2 kernels forced (16
// matrices of 6.5 M values, ms at batch 2 / 4 / 8 / 16): (·, 1280) 8.9-9.2 / 10.9 / 18.8-19.0 /
// 37.7-38.8 whole rows against 10.2 / 11.8-12.1 / 18.3-18.7 / 32.1 sliced, (·, 5120) 10.4 /
// 12.5 / 19.4-19.5 / 36.2-36.9 whole against 9.0-9.3 / 10.8-10.9 / 17.4 / 33.9-34.7 sliced:
// slices pay once the vectors pass about 32 KB.
constexpr int64_t kSliceBudgetAvx2 = 32 * 1024;

// Rows [0, n_rows) of w times each of the n_vectors x: out[s · out_stride + r].
template <class E>
void dot_rows_vectors_typed(const typename E::T* w, int64_t ldw, int k, int64_t n_rows, int n_vectors,
                            const float* const* x, float* out, int64_t out_stride) {
  const Isa isa = active_isa();
  if (isa == Isa::portable) {
    for (int64_t r = 0; r < n_rows; ++r)
      for (int s = 0; s < n_vectors; ++s) dot_rows_portable<E, 1>(w + r * ldw, 0, x[s], k, out + s * out_stride + r);
    return;
  }
  const int64_t budget = has_avx512(isa) ? kSliceBudget : kSliceBudgetAvx2;
  const bool sliced = int64_t(n_vectors) * k * int64_t(sizeof(float)) > budget;
  detail::for_each_row_slice(n_rows, k, sliced ? kSliceColumns : k, [&](int64_t r, int p0, int p1, float* acc) {
    const typename E::T* row = w + r * ldw;
    const typename E::T* ahead =
        sliced ? detail::next_slice(row, p1, k, ldw) : row + kTileAheadBytes / int64_t(sizeof(typename E::T));
    float* o = out + r;
    if (has_avx512(isa)) {
      detail::for_each_vector_tile<detail::kVectorTileAvx512>(n_vectors, [&]<int S>(int s0) {
        dot_row_vectors_avx512<E, S>(row, x + s0, p0, p1, k, acc + 32 * s0, o + s0 * out_stride, out_stride,
                                     s0 == 0 ? ahead : nullptr);
      });
    } else {
      detail::for_each_vector_tile<detail::kVectorTile>(n_vectors, [&]<int S>(int s0) {
        dot_row_vectors_avx2<E, S>(row, x + s0, p0, p1, k, acc + 32 * s0, o + s0 * out_stride, out_stride,
                                   s0 == 0 ? ahead : nullptr);
      });
    }
  });
}

// The vectors of a pass as the weight's products read them (detail::PreparedActivation).
struct PassActivations {
  std::array<detail::Q8Activation, kMaxPassVectors> q8{};
  std::array<const uint16_t*, kMaxPassVectors> bf16{};
};

void dot_rows_vectors(const Matrix& w, int64_t r0, int64_t n_rows, int n_vectors, const float* const* x,
                      const PassActivations& xp, float* out, int64_t out_stride) {
  // One vector: the single product's kernels, which read four f32 rows at a time and prefetch
  // in-row (half, q8_0) where the tiles read one row after another; the bits are the same either way.
  if (n_vectors == 1) return detail::dot_rows(w, r0, n_rows, x[0], {xp.q8[0], xp.bf16[0]}, out);
  const int k = int(w.cols);
  switch (w.dtype) {
    case DType::f32:
      dot_rows_vectors_typed<F32>(static_cast<const float*>(w.row(r0)), w.row_stride, k, n_rows, n_vectors, x, out, out_stride);
      return;
    case DType::f16:
      dot_rows_vectors_typed<F16>(static_cast<const uint16_t*>(w.row(r0)), w.row_stride, k, n_rows, n_vectors, x, out,
                                  out_stride);
      return;
    case DType::bf16:
      if (xp.bf16[0]) return detail::dot_rows_bf16_dp_vectors(w, r0, n_rows, n_vectors, xp.bf16.data(), out, out_stride);
      dot_rows_vectors_typed<BF16>(static_cast<const uint16_t*>(w.row(r0)), w.row_stride, k, n_rows, n_vectors, x, out,
                                   out_stride);
      return;
    case DType::q8_0:
      detail::dot_rows_q8_vectors(w, r0, n_rows, n_vectors, xp.q8.data(), out, out_stride);
      return;
  }
}

}  // namespace

namespace detail {

void dot_rows(const float* w, int64_t ldw, const float* x, int k, int64_t n_rows, float* out) {
  dot_rows_typed<F32>(w, ldw, x, k, n_rows, out);
}

void dot_rows(const Matrix& w, int64_t r0, int64_t n_rows, const float* x, const PreparedActivation& xp, float* out) {
  const int k = int(w.cols);
  switch (w.dtype) {
    case DType::f32:
      dot_rows_typed<F32>(static_cast<const float*>(w.row(r0)), w.row_stride, x, k, n_rows, out);
      return;
    case DType::f16:
      dot_rows_typed<F16>(static_cast<const uint16_t*>(w.row(r0)), w.row_stride, x, k, n_rows, out);
      return;
    case DType::bf16:
      if (xp.bf16) return dot_rows_bf16_dp(w, r0, n_rows, xp.bf16, out);
      dot_rows_typed<BF16>(static_cast<const uint16_t*>(w.row(r0)), w.row_stride, x, k, n_rows, out);
      return;
    case DType::q8_0:
      dot_rows_q8(w, r0, n_rows, xp.q8, out);
      return;
  }
}

void dot_rows_vectors(const Matrix& w, int64_t r0, int64_t n_rows, int n_vectors, const float* const* x, float* out,
                      int64_t out_stride) {
  const int k = int(w.cols);
  if (w.dtype == DType::f16) {
    dot_rows_vectors_typed<F16>(static_cast<const uint16_t*>(w.row(r0)), w.row_stride, k, n_rows, n_vectors, x, out,
                                out_stride);
  } else {
    dot_rows_vectors_typed<F32>(static_cast<const float*>(w.row(r0)), w.row_stride, k, n_rows, n_vectors, x, out,
                                out_stride);
  }
}

}  // namespace detail

namespace {

// Whether bf16 products of this ISA read x rounded to bf16 (vdpbf16ps).
bool bf16_dot_product() { return active_isa() == Isa::avx512_bf16; }

// x prepared for w's products into `buf` (on the calling thread, before the parallel region).
size_t prepared_floats(const Matrix& w) {
  if (w.dtype == DType::q8_0) return detail::q8_activation_floats(int(w.cols));
  if (w.dtype == DType::bf16 && bf16_dot_product()) return detail::bf16_activation_floats(int(w.cols));
  return 0;
}

detail::PreparedActivation prepare_into(const Matrix& w, const float* x, float* buf) {
  if (w.dtype == DType::q8_0) return {detail::quantize_q8_activation_into(x, int(w.cols), buf), nullptr};
  if (w.dtype == DType::bf16 && bf16_dot_product()) return {{}, detail::round_bf16_activation_into(x, int(w.cols), buf)};
  return {};
}

detail::PreparedActivation activation_for(const Matrix& w, const float* x) {
  const size_t floats = prepared_floats(w);
  return floats ? prepare_into(w, x, thread_scratch(kSlotActivation, floats)) : detail::PreparedActivation{};
}

}  // namespace

// The matrix-vector products hand out fixed tasks of rows dynamically: which thread computes a
// task changes from run to run, the arithmetic of each row does not, so results stay bitwise
// the same at any thread count. On a machine shared with other work a thread that is descheduled
// mid-product no longer holds up a fixed half of the rows; the others take its tasks.
void matvec(const Matrix& w, const float* x, const float* bias, float* y, int n_threads, bool accumulate) {
  const int64_t n = w.rows;
  if (n <= 0) return;
  if (n * w.cols < kMinParallelMatvec) n_threads = 1;
  const detail::PreparedActivation xp = activation_for(w, x);
  for_each_chunk(n, n_threads, [&](int64_t r0, int64_t r1) {
    float buf[kMatvecChunk];  // (r1 − r0) dot products
    detail::dot_rows(w, r0, r1 - r0, x, xp, buf);
    for (int64_t r = r0; r < r1; ++r) {
      const float v = bias ? buf[r - r0] + bias[r] : buf[r - r0];
      y[r] = accumulate ? y[r] + v : v;
    }
  });
}

void matvec_swiglu(const Matrix& w1, const Matrix& w2, const float* x, float* h, int n_threads) {
  const int64_t n = w1.rows;
  if (n <= 0) return;
  if (2 * n * w1.cols < kMinParallelMatvec) n_threads = 1;
  const detail::PreparedActivation xp = activation_for(w1, x);  // w1 and w2 share the dtype
  for_each_chunk(n, n_threads, [&](int64_t r0, int64_t r1) {
    float g[kMatvecChunk], u[kMatvecChunk];  // (r1 − r0) gate and up values
    detail::dot_rows(w1, r0, r1 - r0, x, xp, g);
    detail::dot_rows(w2, r0, r1 - r0, x, xp, u);
    silu_mul(g, u, h + r0, r1 - r0);
  });
}

namespace {

// x[0 … n ≤ kMaxPassVectors) prepared for w's products into the calling thread's scratch.
PassActivations activations_for(const Matrix& w, int n, const float* const* x) {
  PassActivations xp;
  const size_t floats = prepared_floats(w);
  if (floats == 0) return xp;
  float* buf = thread_scratch(kSlotActivation, floats * size_t(n));
  for (int s = 0; s < n; ++s) {
    const detail::PreparedActivation a = prepare_into(w, x[s], buf + floats * s);
    xp.q8[s] = a.q8;
    xp.bf16[s] = a.bf16;
  }
  return xp;
}

}  // namespace

// Tasks of rows as in matvec, every vector of the pass inside each chunk.
void matvec_batch(const Matrix& w, int n_vectors, const float* const* x, const float* bias, float* const* y,
                  int n_threads, bool accumulate) {
  const int64_t n = w.rows;
  if (n <= 0) return;
  if (n * w.cols < kMinParallelMatvec) n_threads = 1;
  for (int v0 = 0; v0 < n_vectors; v0 += kMaxPassVectors) {
    const int nv = std::min(kMaxPassVectors, n_vectors - v0);
    const PassActivations xp = activations_for(w, nv, x + v0);
    for_each_chunk(n, n_threads, [&](int64_t r0, int64_t r1) {
      float buf[kMaxPassVectors * kMatvecChunk];  // (nv, r1 − r0) dot products
      dot_rows_vectors(w, r0, r1 - r0, nv, x + v0, xp, buf, kMatvecChunk);
      for (int s = 0; s < nv; ++s) {
        float* ys = y[v0 + s];
        for (int64_t r = r0; r < r1; ++r) {
          const float v = bias ? buf[s * kMatvecChunk + r - r0] + bias[r] : buf[s * kMatvecChunk + r - r0];
          ys[r] = accumulate ? ys[r] + v : v;
        }
      }
    });
  }
}

void matvec_swiglu_batch(const Matrix& w1, const Matrix& w2, int n_vectors, const float* const* x, float* const* h,
                         int n_threads) {
  const int64_t n = w1.rows;
  if (n <= 0) return;
  if (2 * n * w1.cols < kMinParallelMatvec) n_threads = 1;
  for (int v0 = 0; v0 < n_vectors; v0 += kMaxPassVectors) {
    const int nv = std::min(kMaxPassVectors, n_vectors - v0);
    const PassActivations xp = activations_for(w1, nv, x + v0);  // w1 and w2 share the dtype
    for_each_chunk(n, n_threads, [&](int64_t r0, int64_t r1) {
      float g[kMaxPassVectors * kMatvecChunk], u[kMaxPassVectors * kMatvecChunk];  // (nv, r1 − r0)
      dot_rows_vectors(w1, r0, r1 - r0, nv, x + v0, xp, g, kMatvecChunk);
      dot_rows_vectors(w2, r0, r1 - r0, nv, x + v0, xp, u, kMatvecChunk);
      for (int s = 0; s < nv; ++s) silu_mul(g + s * kMatvecChunk, u + s * kMatvecChunk, h[v0 + s] + r0, r1 - r0);
    });
  }
}

}  // namespace mm::kernels
