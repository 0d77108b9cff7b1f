// Packed, cache-blocked GEMM (BLIS loop order); `linear` picks it or the matrix-vector product.
//
// c (m, n) = a (m, k) · B, with B either bᵀ for b (n, k) ["nt", Linear weights, keys] or b (k, n)
// ["nn", values]. Loops: jc over NC columns → pc over KC of k → pack B (kc, nc) into NR-wide
// panels → ic over MC rows → pack A (mc, kc) into MR-tall panels → micro-kernel MR×NR in registers.
// Every element c(i, j) is summed in the same order (k chunks in order, FMAs in k order inside a
// chunk, bias last) whatever the tile it falls in, so a thread split never changes a result.
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstring>

#include "internal.h"

namespace mm::kernels {

using detail::BF16;
using detail::F16;
using detail::F32;
using detail::load_tail16;
using detail::split_range;
using detail::thread_scratch;

namespace {

constexpr int KC = 256;
constexpr int MC = 144;   // multiple of both MR (12 and 6)
constexpr int NC = 3072;  // multiple of both NR (32 and 16)

enum ScratchSlotId { kSlotPackA = 0, kSlotPackB = 1 };

// ---- packing ------------------------------------------------------------------------------------

// a (mc, kc), row stride lda → ap (ceil(mc/mr), kc, mr), zero rows past mc.
void pack_a(const float* a, int64_t lda, int mc, int kc, int mr, float* ap) {
  for (int i0 = 0; i0 < mc; i0 += mr) {
    const int rows = std::min(mr, mc - i0);
    for (int r = 0; r < rows; ++r) {
      const float* src = a + (i0 + r) * lda;
      for (int p = 0; p < kc; ++p) ap[p * mr + r] = src[p];
    }
    for (int r = rows; r < mr; ++r) {
      for (int p = 0; p < kc; ++p) ap[p * mr + r] = 0.0f;
    }
    ap += int64_t(kc) * mr;
  }
}

// Rows [j0, j0 + nc) of b (n, k), columns [p0, p0 + kc) → bp (ceil(nc/nr), kc, nr): panel
// element (p, c) = b(j0 + c, p0 + p), converted to f32 on the way.
void pack_b_nt(const Matrix& b, int64_t j0, int64_t p0, int nc, int kc, int nr, float* bp) {
  alignas(64) float converted[KC];
  const float* f32 = b.f32();
  for (int jb = 0; jb < nc; jb += nr) {
    const int cols = std::min(nr, nc - jb);
    for (int c = 0; c < cols; ++c) {
      const float* src = converted;
      if (f32) {
        src = f32 + (j0 + jb + c) * b.row_stride + p0;
      } else {
        detail::row_to_f32(b.dtype, b.row(j0 + jb + c), p0, kc, converted);
      }
      for (int p = 0; p < kc; ++p) bp[p * nr + c] = src[p];
    }
    for (int c = cols; c < nr; ++c) {
      for (int p = 0; p < kc; ++p) bp[p * nr + c] = 0.0f;
    }
    bp += int64_t(kc) * nr;
  }
}

// Rows [p0, p0 + kc) of b (k, n), columns [j0, j0 + nc) → bp (ceil(nc/nr), kc, nr): panel
// element (p, c) = b(p0 + p, j0 + c), converted to f32 on the way.
void pack_b_nn(const Matrix& b, int64_t p0, int64_t j0, int nc, int kc, int nr, float* bp) {
  const float* f32 = b.f32();
  alignas(64) float blocks[64];  // a q8_0 panel row may start and end inside a block: the blocks it touches
  for (int jb = 0; jb < nc; jb += nr) {
    const int cols = std::min(nr, nc - jb);
    for (int p = 0; p < kc; ++p) {
      float* dst = bp + p * nr;
      if (f32) {
        std::memcpy(dst, f32 + (p0 + p) * b.row_stride + j0 + jb, sizeof(float) * cols);
      } else if (b.dtype == DType::q8_0) {
        const int64_t first = (j0 + jb) / kQ8Block * kQ8Block;
        const int64_t end = (j0 + jb + cols + kQ8Block - 1) / kQ8Block * kQ8Block;
        detail::row_to_f32(b.dtype, b.row(p0 + p), first, end - first, blocks);
        std::memcpy(dst, blocks + (j0 + jb - first), sizeof(float) * cols);
      } else {
        detail::row_to_f32(b.dtype, b.row(p0 + p), j0 + jb, cols, dst);
      }
      for (int c = cols; c < nr; ++c) dst[c] = 0.0f;
    }
    bp += int64_t(kc) * nr;
  }
}

// ---- micro-kernels: c (MR, NR) = [c +] ap · bp [+ bias] -----------------------------------------

MM_TARGET_AVX512 void kernel_avx512(int kc, const float* ap, const float* bp, float* c, int64_t ldc,
                                    bool load_c, const float* bias) {
  constexpr int MR = 12;
  __m512 acc[MR][2];
#pragma GCC unroll 12
  for (int r = 0; r < MR; ++r) {
    acc[r][0] = _mm512_setzero_ps();
    acc[r][1] = _mm512_setzero_ps();
  }
  for (int p = 0; p < kc; ++p) {
    const __m512 b0 = _mm512_load_ps(bp);
    const __m512 b1 = _mm512_load_ps(bp + 16);
#pragma GCC unroll 12
    for (int r = 0; r < MR; ++r) {
      const __m512 av = _mm512_set1_ps(ap[r]);
      acc[r][0] = _mm512_fmadd_ps(av, b0, acc[r][0]);
      acc[r][1] = _mm512_fmadd_ps(av, b1, acc[r][1]);
    }
    ap += MR;
    bp += 32;
  }
  const __m512 bias0 = bias ? _mm512_loadu_ps(bias) : _mm512_setzero_ps();
  const __m512 bias1 = bias ? _mm512_loadu_ps(bias + 16) : _mm512_setzero_ps();
#pragma GCC unroll 12
  for (int r = 0; r < MR; ++r) {
    float* cr = c + r * ldc;
    __m512 v0 = acc[r][0], v1 = acc[r][1];
    if (load_c) {
      v0 = _mm512_add_ps(_mm512_loadu_ps(cr), v0);
      v1 = _mm512_add_ps(_mm512_loadu_ps(cr + 16), v1);
    }
    if (bias) {
      v0 = _mm512_add_ps(v0, bias0);
      v1 = _mm512_add_ps(v1, bias1);
    }
    _mm512_storeu_ps(cr, v0);
    _mm512_storeu_ps(cr + 16, v1);
  }
}

MM_TARGET_AVX2 void kernel_avx2(int kc, const float* ap, const float* bp, float* c, int64_t ldc,
                                bool load_c, const float* bias) {
  constexpr int MR = 6;
  __m256 acc[MR][2];
#pragma GCC unroll 6
  for (int r = 0; r < MR; ++r) {
    acc[r][0] = _mm256_setzero_ps();
    acc[r][1] = _mm256_setzero_ps();
  }
  for (int p = 0; p < kc; ++p) {
    const __m256 b0 = _mm256_load_ps(bp);
    const __m256 b1 = _mm256_load_ps(bp + 8);
#pragma GCC unroll 6
    for (int r = 0; r < MR; ++r) {
      const __m256 av = _mm256_broadcast_ss(ap + r);
      acc[r][0] = _mm256_fmadd_ps(av, b0, acc[r][0]);
      acc[r][1] = _mm256_fmadd_ps(av, b1, acc[r][1]);
    }
    ap += MR;
    bp += 16;
  }
  const __m256 bias0 = bias ? _mm256_loadu_ps(bias) : _mm256_setzero_ps();
  const __m256 bias1 = bias ? _mm256_loadu_ps(bias + 8) : _mm256_setzero_ps();
#pragma GCC unroll 6
  for (int r = 0; r < MR; ++r) {
    float* cr = c + r * ldc;
    __m256 v0 = acc[r][0], v1 = acc[r][1];
    if (load_c) {
      v0 = _mm256_add_ps(_mm256_loadu_ps(cr), v0);
      v1 = _mm256_add_ps(_mm256_loadu_ps(cr + 8), v1);
    }
    if (bias) {
      v0 = _mm256_add_ps(v0, bias0);
      v1 = _mm256_add_ps(v1, bias1);
    }
    _mm256_storeu_ps(cr, v0);
    _mm256_storeu_ps(cr + 8, v1);
  }
}

// Portable: same packed layout, plain loops (MR 4, NR 8).
void kernel_portable(int kc, const float* ap, const float* bp, float* c, int64_t ldc, bool load_c,
                     const float* bias) {
  constexpr int MR = 4, NR = 8;
  float acc[MR][NR] = {};
  for (int p = 0; p < kc; ++p) {
    for (int r = 0; r < MR; ++r) {
      for (int j = 0; j < NR; ++j) acc[r][j] += ap[r] * bp[j];
    }
    ap += MR;
    bp += NR;
  }
  for (int r = 0; r < MR; ++r) {
    for (int j = 0; j < NR; ++j) {
      float v = acc[r][j];
      if (load_c) v = c[r * ldc + j] + v;
      if (bias) v += bias[j];
      c[r * ldc + j] = v;
    }
  }
}

using KernelFn = void (*)(int, const float*, const float*, float*, int64_t, bool, const float*);

struct Geometry {
  int mr, nr;
  KernelFn kernel;
};

Geometry geometry() {
  switch (active_isa()) {
    case Isa::avx512_bf16:
    case Isa::avx512: return {12, 32, kernel_avx512};
    case Isa::avx2: return {6, 16, kernel_avx2};
    case Isa::portable: break;
  }
  return {4, 8, kernel_portable};
}

enum class BLayout { nt, nn };

// b is (n, k) for nt, (k, n) for nn.
void gemm_serial(BLayout layout, const float* a, int64_t lda, const Matrix& b, const float* bias, float* c,
                 int64_t ldc, int m, int n, int k, bool accumulate) {
  if (m <= 0 || n <= 0) return;
  if (k <= 0) {
    for (int i = 0; i < m; ++i) {
      for (int j = 0; j < n; ++j) {
        float v = accumulate ? c[i * ldc + j] : 0.0f;
        if (bias) v += bias[j];
        c[i * ldc + j] = v;
      }
    }
    return;
  }
  const Geometry g = geometry();
  const int nc_max = std::min(NC, (n + g.nr - 1) / g.nr * g.nr);
  const int mc_max = std::min(MC, (m + g.mr - 1) / g.mr * g.mr);
  float* bp = thread_scratch(kSlotPackB, size_t(KC) * nc_max);
  float* ap = thread_scratch(kSlotPackA, size_t(KC) * mc_max);
  alignas(64) float tile[12 * 32];

  for (int jc = 0; jc < n; jc += NC) {
    const int nc = std::min(NC, n - jc);
    for (int pc = 0; pc < k; pc += KC) {
      const int kc = std::min(KC, k - pc);
      const bool load_c = accumulate || pc > 0;
      const bool last = pc + kc >= k;
      if (layout == BLayout::nt) {
        pack_b_nt(b, jc, pc, nc, kc, g.nr, bp);
      } else {
        pack_b_nn(b, pc, jc, nc, kc, g.nr, bp);
      }
      for (int ic = 0; ic < m; ic += MC) {
        const int mc = std::min(MC, m - ic);
        pack_a(a + ic * lda + pc, lda, mc, kc, g.mr, ap);
        for (int jr = 0; jr < nc; jr += g.nr) {
          const int cols = std::min(g.nr, nc - jr);
          const float* bpanel = bp + int64_t(jr / g.nr) * kc * g.nr;
          const float* bias_tile = (last && bias) ? bias + jc + jr : nullptr;
          for (int ir = 0; ir < mc; ir += g.mr) {
            const int rows = std::min(g.mr, mc - ir);
            const float* apanel = ap + int64_t(ir / g.mr) * kc * g.mr;
            float* ct = c + (ic + ir) * ldc + jc + jr;
            if (rows == g.mr && cols == g.nr) {
              g.kernel(kc, apanel, bpanel, ct, ldc, load_c, bias_tile);
            } else {
              // Edge tile: run the same kernel on a full local tile, copy the valid part.
              alignas(64) float bias_pad[32] = {};
              if (bias_tile) std::memcpy(bias_pad, bias_tile, sizeof(float) * cols);
              if (load_c) {
                for (int r = 0; r < rows; ++r) std::memcpy(tile + r * g.nr, ct + r * ldc, sizeof(float) * cols);
              }
              g.kernel(kc, apanel, bpanel, tile, g.nr, load_c, bias_tile ? bias_pad : nullptr);
              for (int r = 0; r < rows; ++r) std::memcpy(ct + r * ldc, tile + r * g.nr, sizeof(float) * cols);
            }
          }
        }
      }
    }
  }
}

// Below this size a parallel region costs more than it saves: run on the calling thread.
constexpr int64_t kMinParallelGemm = 256 * 1024;  // m·n·k

}  // namespace

void gemm_nt_serial(const float* a, int64_t lda, const float* b, int64_t ldb, const float* bias,
                    float* c, int64_t ldc, int m, int n, int k, bool accumulate) {
  gemm_serial(BLayout::nt, a, lda, f32_matrix(b, n, k, ldb), bias, c, ldc, m, n, k, accumulate);
}

void gemm_nn_serial(const float* a, int64_t lda, const float* b, int64_t ldb, float* c, int64_t ldc,
                    int m, int n, int k, bool accumulate) {
  gemm_serial(BLayout::nn, a, lda, f32_matrix(b, k, n, ldb), nullptr, c, ldc, m, n, k, accumulate);
}

void gemm_nt_serial(const float* a, int64_t lda, const Matrix& b, const float* bias, float* c, int64_t ldc, int m,
                    bool accumulate) {
  gemm_serial(BLayout::nt, a, lda, b, bias, c, ldc, m, int(b.rows), int(b.cols), accumulate);
}

void gemm_nn_serial(const float* a, int64_t lda, const Matrix& b, float* c, int64_t ldc, int m, bool accumulate) {
  gemm_serial(BLayout::nn, a, lda, b, nullptr, c, ldc, m, int(b.cols), int(b.rows), accumulate);
}

void linear(const float* x, int64_t ldx, const Matrix& w, const float* bias, float* y, int64_t ldy, int m,
            int n_threads, bool accumulate) {
  const int n = int(w.rows), k = int(w.cols);
  if (m <= 0 || n <= 0) return;
  if (m == 1) {
    matvec(w, x, bias, y, n_threads, accumulate);
    return;
  }
  if (int64_t(m) * n * k < kMinParallelGemm) n_threads = 1;
  const Geometry g = geometry();
  const int64_t n_panels = (n + g.nr - 1) / g.nr;
  const int64_t m_panels = (m + g.mr - 1) / g.mr;
  // Split the columns (each thread reads only its rows of w) unless there are too few of them.
  const bool split_n = n_panels >= 2 * n_threads || n_panels >= m_panels;
  const int64_t units = split_n ? n_panels : m_panels;
  const int nt = int(std::max<int64_t>(1, std::min<int64_t>(n_threads, units)));
#pragma omp parallel num_threads(nt)
  {
    const int parts = omp_get_num_threads(), part = omp_get_thread_num();
    int64_t b, e;
    if (split_n) {
      split_range(n, parts, part, g.nr, &b, &e);
      if (e > b) {
        Matrix rows = w;
        rows.data = w.row(b);
        rows.rows = e - b;
        gemm_serial(BLayout::nt, x, ldx, rows, bias ? bias + b : nullptr, y + b, ldy, m, int(e - b), k, accumulate);
      }
    } else {
      split_range(m, parts, part, g.mr, &b, &e);
      if (e > b) {
        gemm_serial(BLayout::nt, x + b * ldx, ldx, w, bias, y + b * ldy, ldy, int(e - b), n, k, accumulate);
      }
    }
  }
}

}  // namespace mm::kernels
