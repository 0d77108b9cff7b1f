// Multi-head attention over strided q/k/v layouts.
//
// Few queries (decoding): one task per (head, query): scores by dot products over the visible keys,
// softmax, weighted sum of values. Many queries (prefill, encoder): one task per (head, block of
// kQueryBlock queries): S = Q Kᵀ and O = P V with the packed GEMM, softmax row by row in between.
// Each task is computed by one thread, so results do not depend on the thread count.
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstring>

#include "internal.h"

namespace mm::kernels {

namespace {

constexpr int kQueryBlock = 60;    // multiple of the GEMM MR (12 and 6)
constexpr int kSmallQueries = 8;   // below this, the per-query path
constexpr int kMaxSharedSequences = detail::kMaxPassVectors;  // per pass of attention_shared_kv
enum ScratchSlotId { kSlotScores = 2, kSlotQuery = 4 };

// out (dim) = Σ_j p[j] · v(j, :), v row stride v_row, v of element type E.
// 128 dims (8 zmm accumulators) per pass over the rows of v: for DeepMesh's head size the values
// are streamed once, each row's two 256-byte halves read back to back (a decoding step at a full
// window reads ~0.8 GB of cache per token, most of it here and in the score dot products).
template <class E, int W>
MM_TARGET_AVX512 inline void weighted_sum_cols_avx512(const float* p, const typename E::T* v, int64_t v_row, int n,
                                                      float* out) {
  __m512 acc[W];
  for (int c = 0; c < W; ++c) acc[c] = _mm512_setzero_ps();
  // Rows a few (≥ 2 KB) ahead are prefetched: the hardware prefetchers alone fall short (see dot_rows).
  constexpr int64_t kRowBytes = int64_t(sizeof(typename E::T)) * 16 * W;
  constexpr int kLine = 64 / sizeof(typename E::T);  // elements per cache line
  const int64_t ahead = std::max<int64_t>(1, 2048 / kRowBytes) * v_row;
  for (int j = 0; j < n; ++j, v += v_row) {
    const __m512 pj = _mm512_set1_ps(p[j]);
    for (int c = 0; c < 16 * W; c += kLine) _mm_prefetch(reinterpret_cast<const char*>(v + ahead + c), _MM_HINT_T0);
    for (int c = 0; c < W; ++c) acc[c] = _mm512_fmadd_ps(pj, E::load16(v + 16 * c), acc[c]);
  }
  for (int c = 0; c < W; ++c) _mm512_storeu_ps(out + 16 * c, acc[c]);
}

template <class E>
MM_TARGET_AVX512 void weighted_sum_avx512(const float* p, const typename E::T* v, int64_t v_row, int n, int dim,
                                          float* out) {
  int d0 = 0;
  for (; d0 + 128 <= dim; d0 += 128) weighted_sum_cols_avx512<E, 8>(p, v + d0, v_row, n, out + d0);
  for (; d0 + 64 <= dim; d0 += 64) weighted_sum_cols_avx512<E, 4>(p, v + d0, v_row, n, out + d0);
  for (; d0 < dim; d0 += 16) {
    const int width = std::min(16, dim - d0);
    const __mmask16 mask = static_cast<__mmask16>(width == 16 ? 0xffffu : (1u << width) - 1u);
    __m512 acc = _mm512_setzero_ps();
    const typename E::T* vj = v + d0;
    for (int j = 0; j < n; ++j, vj += v_row) {
      acc = _mm512_fmadd_ps(_mm512_set1_ps(p[j]), detail::load_tail16<E>(vj, width, mask), acc);
    }
    _mm512_mask_storeu_ps(out + d0, mask, acc);
  }
}

// weighted_sum_avx512 for S sequences at once over the same v: out[s] (dim) = Σ_j p[s][j] · v(j, :).
// Each 16-value column of each sequence is the same chain of FMAs over j as there, whatever the
// grouping of columns and sequences, so each out[s] is weighted_sum_avx512's bit for bit; v's
// rows are read once for all S.
template <class E, int W, int S>
MM_TARGET_AVX512 inline void weighted_sum_cols_vectors_avx512(const float* const* p, const typename E::T* v,
                                                              int64_t v_row, int n, int width, float* const* out) {
  __m512 acc[S][W];
  for (int s = 0; s < S; ++s)
    for (int c = 0; c < W; ++c) acc[s][c] = _mm512_setzero_ps();
  // width < 16 · W only for the last, masked column (W = 1).
  const __mmask16 mask = static_cast<__mmask16>(width >= 16 ? 0xffffu : (1u << width) - 1u);
  for (int j = 0; j < n; ++j, v += v_row) {
    __m512 vj[W];
    for (int c = 0; c < W; ++c) vj[c] = width >= 16 * W ? E::load16(v + 16 * c) : detail::load_tail16<E>(v, width, mask);
    for (int s = 0; s < S; ++s) {
      const __m512 pj = _mm512_set1_ps(p[s][j]);
      for (int c = 0; c < W; ++c) acc[s][c] = _mm512_fmadd_ps(pj, vj[c], acc[s][c]);
    }
  }
  for (int s = 0; s < S; ++s) {
    for (int c = 0; c < W; ++c) {
      if (width >= 16 * W) {
        _mm512_storeu_ps(out[s] + 16 * c, acc[s][c]);
      } else {
        _mm512_mask_storeu_ps(out[s], mask, acc[s][c]);
      }
    }
  }
}

template <class E>
MM_TARGET_AVX512 void weighted_sum_vectors_avx512(int n_seq, const float* const* p, const typename E::T* v,
                                                  int64_t v_row, int n, int dim, float* const* out) {
  constexpr int kSeqTile = 4;  // 4 sequences × 4 columns: 16 accumulators
  for (int s0 = 0; s0 < n_seq; s0 += kSeqTile) {
    const int ns = std::min(kSeqTile, n_seq - s0);
    float* o[kSeqTile];
    int d0 = 0;
    auto columns = [&]<int W>(int width) {
      for (int s = 0; s < ns; ++s) o[s] = out[s0 + s] + d0;
      detail::for_each_vector_tile<kSeqTile>(ns, [&]<int S>(int) {
        weighted_sum_cols_vectors_avx512<E, W, S>(p + s0, v + d0, v_row, n, width, o);
      });
    };
    for (; d0 + 64 <= dim; d0 += 64) columns.template operator()<4>(64);
    for (; d0 < dim; d0 += 16) columns.template operator()<1>(std::min(16, dim - d0));
  }
}

template <class E>
MM_TARGET_AVX2 void weighted_sum_avx2(const float* p, const typename E::T* v, int64_t v_row, int n, int dim,
                                      float* out) {
  int d0 = 0;
  for (; d0 + 32 <= dim; d0 += 32) {
    __m256 acc0 = _mm256_setzero_ps(), acc1 = _mm256_setzero_ps();
    __m256 acc2 = _mm256_setzero_ps(), acc3 = _mm256_setzero_ps();
    const typename E::T* vj = v + d0;
    for (int j = 0; j < n; ++j, vj += v_row) {
      const __m256 pj = _mm256_set1_ps(p[j]);
      acc0 = _mm256_fmadd_ps(pj, E::load8(vj), acc0);
      acc1 = _mm256_fmadd_ps(pj, E::load8(vj + 8), acc1);
      acc2 = _mm256_fmadd_ps(pj, E::load8(vj + 16), acc2);
      acc3 = _mm256_fmadd_ps(pj, E::load8(vj + 24), acc3);
    }
    _mm256_storeu_ps(out + d0, acc0);
    _mm256_storeu_ps(out + d0 + 8, acc1);
    _mm256_storeu_ps(out + d0 + 16, acc2);
    _mm256_storeu_ps(out + d0 + 24, acc3);
  }
  for (; d0 < dim; ++d0) {
    float acc = 0.0f;
    for (int j = 0; j < n; ++j) acc = std::fma(p[j], E::scalar(v + j * v_row + d0), acc);
    out[d0] = acc;
  }
}

template <class E>
void weighted_sum_portable(const float* p, const typename E::T* v, int64_t v_row, int n, int dim, float* out) {
  for (int d = 0; d < dim; ++d) out[d] = 0.0f;
  for (int j = 0; j < n; ++j) {
    const float pj = p[j];
    const typename E::T* vj = v + j * v_row;
    for (int d = 0; d < dim; ++d) out[d] = std::fma(pj, E::scalar(vj + d), out[d]);
  }
}

template <class E>
void weighted_sum(const float* p, const typename E::T* v, int64_t v_row, int n, int dim, float* out) {
  switch (active_isa()) {
    case Isa::avx512_bf16:
    case Isa::avx512: weighted_sum_avx512<E>(p, v, v_row, n, dim, out); return;
    case Isa::avx2: weighted_sum_avx2<E>(p, v, v_row, n, dim, out); return;
    case Isa::portable: break;
  }
  weighted_sum_portable<E>(p, v, v_row, n, dim, out);
}

// weighted_sum over q8_0 rows of v (v_row elements apart, dim a multiple of 32). Each value is
// widened exactly (an f16 scale times an int8 fits f32's mantissa), then the chain of FMAs per
// output is weighted_sum's over f32 rows holding those values: the same bits on every ISA.
MM_TARGET_AVX512 inline __m512 widen16_q8_avx512(const int8_t* q, __m512 d) {
  const __m128i bytes = _mm_loadu_si128(reinterpret_cast<const __m128i*>(q));
  return _mm512_mul_ps(d, _mm512_cvtepi32_ps(_mm512_cvtepi8_epi32(bytes)));
}

// W blocks (32 · W dims) per pass over the rows.
template <int W>
MM_TARGET_AVX512 inline void weighted_sum_q8_blocks_avx512(const float* p, const BlockQ8_0* v, int64_t v_row_blocks,
                                                           int n, float* out) {
  __m512 acc[2 * W];
  for (int c = 0; c < 2 * W; ++c) acc[c] = _mm512_setzero_ps();
  const int64_t ahead = std::max<int64_t>(1, 2048 / (W * kQ8BlockBytes)) * v_row_blocks;
  for (int j = 0; j < n; ++j, v += v_row_blocks) {
    const __m512 pj = _mm512_set1_ps(p[j]);
    const char* next = reinterpret_cast<const char*>(v + ahead);
    for (int c = 0; c < W * kQ8BlockBytes; c += 64) _mm_prefetch(next + c, _MM_HINT_T0);
    for (int b = 0; b < W; ++b) {
      const __m512 d = _mm512_cvtph_ps(_mm256_set1_epi16(static_cast<short>(v[b].d)));
      acc[2 * b] = _mm512_fmadd_ps(pj, widen16_q8_avx512(v[b].qs, d), acc[2 * b]);
      acc[2 * b + 1] = _mm512_fmadd_ps(pj, widen16_q8_avx512(v[b].qs + 16, d), acc[2 * b + 1]);
    }
  }
  for (int c = 0; c < 2 * W; ++c) _mm512_storeu_ps(out + 16 * c, acc[c]);
}

MM_TARGET_AVX512 void weighted_sum_q8_avx512(const float* p, const BlockQ8_0* v, int64_t v_row, int n, int dim,
                                             float* out) {
  int b = 0;
  const int nb = dim / kQ8Block;
  for (; b + 4 <= nb; b += 4) weighted_sum_q8_blocks_avx512<4>(p, v + b, v_row / kQ8Block, n, out + kQ8Block * b);
  for (; b < nb; ++b) weighted_sum_q8_blocks_avx512<1>(p, v + b, v_row / kQ8Block, n, out + kQ8Block * b);
}

MM_TARGET_AVX2 void weighted_sum_q8_avx2(const float* p, const BlockQ8_0* v, int64_t v_row, int n, int dim,
                                         float* out) {
  const int64_t v_row_blocks = v_row / kQ8Block;
  for (int b = 0; b < dim / kQ8Block; ++b) {
    __m256 acc[4];
    for (int c = 0; c < 4; ++c) acc[c] = _mm256_setzero_ps();
    const BlockQ8_0* vj = v + b;
    for (int j = 0; j < n; ++j, vj += v_row_blocks) {
      const __m256 pj = _mm256_set1_ps(p[j]);
      const __m256 d = _mm256_set1_ps(_cvtsh_ss(vj->d));
      for (int c = 0; c < 4; ++c) {
        const __m128i q = _mm_loadl_epi64(reinterpret_cast<const __m128i*>(vj->qs + 8 * c));
        acc[c] = _mm256_fmadd_ps(pj, _mm256_mul_ps(d, _mm256_cvtepi32_ps(_mm256_cvtepi8_epi32(q))), acc[c]);
      }
    }
    for (int c = 0; c < 4; ++c) _mm256_storeu_ps(out + kQ8Block * b + 8 * c, acc[c]);
  }
}

void weighted_sum_q8_portable(const float* p, const BlockQ8_0* v, int64_t v_row, int n, int dim, float* out) {
  for (int d = 0; d < dim; ++d) out[d] = 0.0f;
  for (int j = 0; j < n; ++j) {
    const BlockQ8_0* vj = v + j * (v_row / kQ8Block);
    for (int b = 0; b < dim / kQ8Block; ++b) {
      const float d = f16_to_f32(vj[b].d);
      for (int i = 0; i < kQ8Block; ++i) {
        out[kQ8Block * b + i] = std::fma(p[j], d * float(vj[b].qs[i]), out[kQ8Block * b + i]);
      }
    }
  }
}

void weighted_sum_q8(const float* p, const BlockQ8_0* v, int64_t v_row, int n, int dim, float* out) {
  switch (active_isa()) {
    case Isa::avx512_bf16:
    case Isa::avx512: weighted_sum_q8_avx512(p, v, v_row, n, dim, out); return;
    case Isa::avx2: weighted_sum_q8_avx2(p, v, v_row, n, dim, out); return;
    case Isa::portable: break;
  }
  weighted_sum_q8_portable(p, v, v_row, n, dim, out);
}

// Head h's keys or values as a matrix of n rows.
Matrix head_rows(const AttentionArgs& a, const void* base, int64_t row, int64_t head, int h, int64_t n) {
  return {a.kv_dtype, static_cast<const char*>(base) + dtype_row_bytes(a.kv_dtype, h * head), n, a.head_dim, row};
}

inline int visible_keys(const AttentionArgs& a, int i) {
  return a.causal ? std::min(a.n_kv, i + (a.n_kv - a.n_q) + 1) : a.n_kv;
}

// The attention weights of n scores: softmax of the scores times the scale.
void scaled_softmax(float* scores, int n, float scale) {
  for (int j = 0; j < n; ++j) scores[j] *= scale;
  softmax(scores, n);
}

void attend_one(const AttentionArgs& a, int h, int i, float* scores) {
  const int n_vis = visible_keys(a, i);
  const float* q = a.q + i * a.q_row + h * a.q_head;
  float* o = a.out + i * a.out_row + h * a.out_head;
  if (n_vis <= 0) {
    std::memset(o, 0, sizeof(float) * a.head_dim);
    return;
  }
  // q8_0 keys: integer dot products against the query quantized per block, as q8_0 weights do.
  detail::PreparedActivation xp;
  if (a.kv_dtype == DType::q8_0) {
    xp.q8 = detail::quantize_q8_activation_into(
        q, a.head_dim, detail::thread_scratch(kSlotQuery, detail::q8_activation_floats(a.head_dim)));
  }
  detail::dot_rows(head_rows(a, a.k, a.k_row, a.k_head, h, n_vis), 0, n_vis, q, xp, scores);
  scaled_softmax(scores, n_vis, a.scale);
  const Matrix v = head_rows(a, a.v, a.v_row, a.v_head, h, n_vis);
  if (a.kv_dtype == DType::q8_0) {
    weighted_sum_q8(scores, static_cast<const BlockQ8_0*>(v.data), a.v_row, n_vis, a.head_dim, o);
  } else if (a.kv_dtype == DType::f16) {
    weighted_sum<detail::F16>(scores, static_cast<const uint16_t*>(v.data), a.v_row, n_vis, a.head_dim, o);
  } else {
    weighted_sum<detail::F32>(scores, static_cast<const float*>(v.data), a.v_row, n_vis, a.head_dim, o);
  }
}

void attend_block(const AttentionArgs& a, int h, int i0, int bq, float* scores) {
  const int n_vis_max = visible_keys(a, i0 + bq - 1);
  float* o = a.out + i0 * a.out_row + h * a.out_head;
  if (n_vis_max <= 0) {
    for (int r = 0; r < bq; ++r) std::memset(o + r * a.out_row, 0, sizeof(float) * a.head_dim);
    return;
  }
  // scores (bq, n_vis_max) = Q (bq, d) · K (n_vis_max, d)ᵀ
  gemm_nt_serial(a.q + i0 * a.q_row + h * a.q_head, a.q_row, head_rows(a, a.k, a.k_row, a.k_head, h, n_vis_max),
                 nullptr, scores, n_vis_max, bq, false);
  for (int r = 0; r < bq; ++r) {
    float* s = scores + int64_t(r) * n_vis_max;
    const int n_vis = visible_keys(a, i0 + r);
    if (n_vis > 0) scaled_softmax(s, n_vis, a.scale);
    for (int j = std::max(n_vis, 0); j < n_vis_max; ++j) s[j] = 0.0f;
  }
  // out (bq, d) = P (bq, n_vis_max) · V (n_vis_max, d)
  gemm_nn_serial(scores, n_vis_max, head_rows(a, a.v, a.v_row, a.v_head, h, n_vis_max), o, a.out_row, bq, false);
}

// attend_one for query 0 of every sequence, on head h: the scores of all of them by the batched
// tiles over K, softmax each, the weighted sums over V together (AVX-512 only).
void attend_one_shared(const AttentionArgs& a, int h, int n_seq, const float* const* q, float* const* out,
                       float* scores) {
  const int n = a.n_kv;
  const float* qh[kMaxSharedSequences];
  float* oh[kMaxSharedSequences];
  const float* ph[kMaxSharedSequences];
  for (int s = 0; s < n_seq; ++s) {
    qh[s] = q[s] + h * a.q_head;
    oh[s] = out[s] + h * a.out_head;
    ph[s] = scores + int64_t(s) * n;
  }
  detail::dot_rows_vectors(head_rows(a, a.k, a.k_row, a.k_head, h, n), 0, n, n_seq, qh, scores, n);
  for (int s = 0; s < n_seq; ++s) scaled_softmax(scores + int64_t(s) * n, n, a.scale);
  const Matrix v = head_rows(a, a.v, a.v_row, a.v_head, h, n);
  if (a.kv_dtype == DType::f16) {
    weighted_sum_vectors_avx512<detail::F16>(n_seq, ph, static_cast<const uint16_t*>(v.data), a.v_row, n, a.head_dim, oh);
  } else {
    weighted_sum_vectors_avx512<detail::F32>(n_seq, ph, static_cast<const float*>(v.data), a.v_row, n, a.head_dim, oh);
  }
}

}  // namespace

void attention_shared_kv(const AttentionArgs& a, int n_seq, const float* const* q, float* const* out, int n_threads) {
  if (n_seq <= 0 || a.n_head <= 0) return;
  if (!has_avx512(active_isa()) || a.n_kv <= 0 || a.n_q != 1 || a.kv_dtype == DType::q8_0) {
    for (int s = 0; s < n_seq; ++s) {
      AttentionArgs one = a;
      one.q = q[s];
      one.out = out[s];
      attention(one, n_threads);
    }
    return;
  }
  if (int64_t(a.n_head) * n_seq * a.n_kv * a.head_dim < 64 * 1024) n_threads = 1;
  const int nt = std::max(1, std::min(n_threads, a.n_head));
  for (int s0 = 0; s0 < n_seq; s0 += kMaxSharedSequences) {
    const int ns = std::min(kMaxSharedSequences, n_seq - s0);
#pragma omp parallel num_threads(nt)
    {
      float* scores = detail::thread_scratch(kSlotScores, size_t(ns) * size_t(a.n_kv));
#pragma omp for schedule(dynamic, 1)
      for (int h = 0; h < a.n_head; ++h) attend_one_shared(a, h, ns, q + s0, out + s0, scores);
    }
  }
}

void attention(const AttentionArgs& a, int n_threads) {
  if (a.n_q <= 0 || a.n_head <= 0) return;
  // Too little work for a parallel region to pay off.
  if (int64_t(a.n_head) * a.n_q * a.n_kv * a.head_dim < 64 * 1024) n_threads = 1;
  if (a.n_q < kSmallQueries) {
    const int n_tasks = a.n_head * a.n_q;
    const int nt = std::max(1, std::min(n_threads, n_tasks));
#pragma omp parallel num_threads(nt)
    {
      float* scores = detail::thread_scratch(kSlotScores, size_t(std::max(a.n_kv, 1)));
      // Dynamic, as in matvec: a descheduled thread does not hold up a fixed share of the heads.
#pragma omp for schedule(dynamic, 1)
      for (int t = 0; t < n_tasks; ++t) attend_one(a, t / a.n_q, t % a.n_q, scores);
    }
    return;
  }
  const int n_blocks = (a.n_q + kQueryBlock - 1) / kQueryBlock;
  const int n_tasks = a.n_head * n_blocks;
  const int nt = std::max(1, std::min(n_threads, n_tasks));
#pragma omp parallel num_threads(nt)
  {
    float* scores = detail::thread_scratch(kSlotScores, size_t(kQueryBlock) * std::max(a.n_kv, 1));
    // Later query blocks see more keys under the causal mask: hand tasks out dynamically.
#pragma omp for schedule(dynamic, 1)
    for (int t = 0; t < n_tasks; ++t) {
      const int h = t % a.n_head;
      const int b = n_blocks - 1 - t / a.n_head;  // heaviest blocks first
      const int i0 = b * kQueryBlock;
      attend_block(a, h, i0, std::min(kQueryBlock, a.n_q - i0), scores);
    }
  }
}

}  // namespace mm::kernels
