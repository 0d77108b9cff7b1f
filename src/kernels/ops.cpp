// Row-wise and element-wise kernels: norms, softmax, activations, RoPE.
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstring>

#include "internal.h"

namespace mm::kernels {

namespace {

// Sum of x[j] and of x[j]² in 16 interleaved lanes (vectorisable without reassociation flags),
// lanes combined in a fixed order.
constexpr int kLanes = 16;

float lane_sum(const float* x, int n) {
  float s[kLanes] = {};
  int j = 0;
  for (; j + kLanes <= n; j += kLanes) {
    for (int l = 0; l < kLanes; ++l) s[l] += x[j + l];
  }
  for (int l = 0; j < n; ++j, ++l) s[l] += x[j];
  float t = 0.0f;
  for (int l = 0; l < kLanes; ++l) t += s[l];
  return t;
}

float lane_sum_sq(const float* x, int n, float shift) {
  float s[kLanes] = {};
  int j = 0;
  for (; j + kLanes <= n; j += kLanes) {
    for (int l = 0; l < kLanes; ++l) {
      const float d = x[j + l] - shift;
      s[l] += d * d;
    }
  }
  for (int l = 0; j < n; ++j, ++l) {
    const float d = x[j] - shift;
    s[l] += d * d;
  }
  float t = 0.0f;
  for (int l = 0; l < kLanes; ++l) t += s[l];
  return t;
}

inline float silu_scalar(float a) { return a / (1.0f + std::exp(-a)); }

MM_TARGET_AVX512 void silu_mul_avx512(const float* a, const float* b, float* h, int64_t n) {
  int64_t j = 0;
  const __m512 one = _mm512_set1_ps(1.0f);
  for (; j + 16 <= n; j += 16) {
    const __m512 av = _mm512_loadu_ps(a + j);
    const __m512 e = detail::exp512(_mm512_sub_ps(_mm512_setzero_ps(), av));
    const __m512 s = _mm512_div_ps(av, _mm512_add_ps(one, e));
    _mm512_storeu_ps(h + j, b ? _mm512_mul_ps(s, _mm512_loadu_ps(b + j)) : s);
  }
  if (j < n) {
    const __mmask16 mask = static_cast<__mmask16>((1u << (n - j)) - 1u);
    const __m512 av = _mm512_maskz_loadu_ps(mask, a + j);
    const __m512 e = detail::exp512(_mm512_sub_ps(_mm512_setzero_ps(), av));
    const __m512 s = _mm512_div_ps(av, _mm512_add_ps(one, e));
    _mm512_mask_storeu_ps(h + j, mask, b ? _mm512_mul_ps(s, _mm512_maskz_loadu_ps(mask, b + j)) : s);
  }
}

MM_TARGET_AVX2 void silu_mul_avx2(const float* a, const float* b, float* h, int64_t n) {
  int64_t j = 0;
  const __m256 one = _mm256_set1_ps(1.0f);
  for (; j + 8 <= n; j += 8) {
    const __m256 av = _mm256_loadu_ps(a + j);
    const __m256 e = detail::exp256(_mm256_sub_ps(_mm256_setzero_ps(), av));
    const __m256 s = _mm256_div_ps(av, _mm256_add_ps(one, e));
    _mm256_storeu_ps(h + j, b ? _mm256_mul_ps(s, _mm256_loadu_ps(b + j)) : s);
  }
  for (; j < n; ++j) h[j] = b ? silu_scalar(a[j]) * b[j] : silu_scalar(a[j]);
}

MM_TARGET_AVX512 void exp_avx512(float* x, int64_t n) {
  int64_t j = 0;
  for (; j + 16 <= n; j += 16) _mm512_storeu_ps(x + j, detail::exp512(_mm512_loadu_ps(x + j)));
  if (j < n) {
    const __mmask16 mask = static_cast<__mmask16>((1u << (n - j)) - 1u);
    _mm512_mask_storeu_ps(x + j, mask, detail::exp512(_mm512_maskz_loadu_ps(mask, x + j)));
  }
}

MM_TARGET_AVX2 void exp_avx2(float* x, int64_t n) {
  int64_t j = 0;
  for (; j + 8 <= n; j += 8) _mm256_storeu_ps(x + j, detail::exp256(_mm256_loadu_ps(x + j)));
  for (; j < n; ++j) x[j] = std::exp(x[j]);
}

// max over x, then x = exp(x − max) and the sum, in one pass each.
MM_TARGET_AVX512 void softmax_avx512(float* x, int n) {
  __m512 mv = _mm512_set1_ps(-INFINITY);
  int j = 0;
  for (; j + 16 <= n; j += 16) mv = _mm512_max_ps(mv, _mm512_loadu_ps(x + j));
  const __mmask16 tail = static_cast<__mmask16>((1u << (n - j)) - 1u);
  if (j < n) mv = _mm512_mask_max_ps(mv, tail, mv, _mm512_maskz_loadu_ps(tail, x + j));
  const __m512 mx = _mm512_set1_ps(_mm512_reduce_max_ps(mv));
  __m512 sv = _mm512_setzero_ps();
  for (j = 0; j + 16 <= n; j += 16) {
    const __m512 e = detail::exp512(_mm512_sub_ps(_mm512_loadu_ps(x + j), mx));
    sv = _mm512_add_ps(sv, e);
    _mm512_storeu_ps(x + j, e);
  }
  if (j < n) {
    const __m512 e = detail::exp512(_mm512_sub_ps(_mm512_maskz_loadu_ps(tail, x + j), mx));
    sv = _mm512_mask_add_ps(sv, tail, sv, e);
    _mm512_mask_storeu_ps(x + j, tail, e);
  }
  const __m512 inv = _mm512_set1_ps(1.0f / _mm512_reduce_add_ps(sv));
  for (j = 0; j + 16 <= n; j += 16) _mm512_storeu_ps(x + j, _mm512_mul_ps(_mm512_loadu_ps(x + j), inv));
  if (j < n) _mm512_mask_storeu_ps(x + j, tail, _mm512_mul_ps(_mm512_maskz_loadu_ps(tail, x + j), inv));
}

MM_TARGET_AVX2 void softmax_avx2(float* x, int n) {
  float mx = -INFINITY;
  for (int j = 0; j < n; ++j) mx = std::max(mx, x[j]);
  const __m256 mxv = _mm256_set1_ps(mx);
  __m256 sv = _mm256_setzero_ps();
  int j = 0;
  for (; j + 8 <= n; j += 8) {
    const __m256 e = detail::exp256(_mm256_sub_ps(_mm256_loadu_ps(x + j), mxv));
    sv = _mm256_add_ps(sv, e);
    _mm256_storeu_ps(x + j, e);
  }
  float sum = detail::hsum256(sv);
  for (; j < n; ++j) {
    x[j] = std::exp(x[j] - mx);
    sum += x[j];
  }
  const float inv = 1.0f / sum;
  for (j = 0; j < n; ++j) x[j] *= inv;
}

void softmax_portable(float* x, int n) {
  float mx = -INFINITY;
  for (int j = 0; j < n; ++j) mx = std::max(mx, x[j]);
  for (int j = 0; j < n; ++j) x[j] = std::exp(x[j] - mx);
  const float inv = 1.0f / lane_sum(x, n);
  for (int j = 0; j < n; ++j) x[j] *= inv;
}

constexpr int kRowsPerThreadMin = 4;

}  // namespace

void rmsnorm(const float* x, const float* weight, float* y, int m, int n, float eps, int n_threads) {
  const int nt = std::max(1, std::min(n_threads, m / kRowsPerThreadMin));
#pragma omp parallel for num_threads(nt) schedule(static) if (nt > 1)
  for (int i = 0; i < m; ++i) {
    const float* xr = x + int64_t(i) * n;
    float* yr = y + int64_t(i) * n;
    const float inv = 1.0f / std::sqrt(lane_sum_sq(xr, n, 0.0f) / float(n) + eps);
    for (int j = 0; j < n; ++j) yr[j] = (xr[j] * inv) * weight[j];
  }
}

void layernorm(const float* x, const float* weight, const float* bias, float* y, int m, int n,
               float eps, int n_threads) {
  const int nt = std::max(1, std::min(n_threads, m / kRowsPerThreadMin));
#pragma omp parallel for num_threads(nt) schedule(static) if (nt > 1)
  for (int i = 0; i < m; ++i) {
    const float* xr = x + int64_t(i) * n;
    float* yr = y + int64_t(i) * n;
    const float mean = lane_sum(xr, n) / float(n);
    const float var = lane_sum_sq(xr, n, mean) / float(n);
    const float inv = 1.0f / std::sqrt(var + eps);
    for (int j = 0; j < n; ++j) yr[j] = ((xr[j] - mean) * inv) * weight[j] + bias[j];
  }
}

void softmax(float* x, int n) {
  if (n <= 0) return;
  switch (active_isa()) {
    case Isa::avx512_bf16:
    case Isa::avx512: softmax_avx512(x, n); return;
    case Isa::avx2: softmax_avx2(x, n); return;
    case Isa::portable: break;
  }
  softmax_portable(x, n);
}

void exp_inplace(float* x, int64_t n) {
  switch (active_isa()) {
    case Isa::avx512_bf16:
    case Isa::avx512: exp_avx512(x, n); return;
    case Isa::avx2: exp_avx2(x, n); return;
    case Isa::portable: break;
  }
  for (int64_t j = 0; j < n; ++j) x[j] = std::exp(x[j]);
}

void silu_mul(const float* a, const float* b, float* h, int64_t n) {
  switch (active_isa()) {
    case Isa::avx512_bf16:
    case Isa::avx512: silu_mul_avx512(a, b, h, n); return;
    case Isa::avx2: silu_mul_avx2(a, b, h, n); return;
    case Isa::portable: break;
  }
  for (int64_t j = 0; j < n; ++j) h[j] = b ? silu_scalar(a[j]) * b[j] : silu_scalar(a[j]);
}

void silu(float* x, int64_t n) { silu_mul(x, nullptr, x, n); }

void gelu(float* x, int64_t n) {
  constexpr float kInvSqrt2 = 0.70710678118654752f;
  for (int64_t j = 0; j < n; ++j) x[j] = 0.5f * x[j] * (1.0f + std::erf(x[j] * kInvSqrt2));
}

void add(float* y, const float* x, int64_t n) {
  for (int64_t j = 0; j < n; ++j) y[j] += x[j];
}

float round_bf16(float x) {
  if (std::isnan(x)) return x;
  uint32_t u;
  std::memcpy(&u, &x, sizeof(u));
  u += 0x7fffu + ((u >> 16) & 1u);  // round to nearest, ties to even (inf stays inf)
  u &= 0xffff0000u;
  float r;
  std::memcpy(&r, &u, sizeof(r));
  return r;
}

void rope_theta(int dim, float base, float* theta_out) {
  for (int i = 0; i < dim / 2; ++i) theta_out[i] = static_cast<float>(1.0 / std::pow(double(base), 2.0 * i / dim));
}

void rope_table(int64_t pos, int half, const float* theta, bool round_to_bf16, float* cos_out, float* sin_out) {
  const float p = static_cast<float>(pos);
  for (int i = 0; i < half; ++i) {
    const float angle = p * theta[i];
    float c = static_cast<float>(std::cos(double(angle)));
    float s = static_cast<float>(std::sin(double(angle)));
    if (round_to_bf16) {
      c = round_bf16(c);
      s = round_bf16(s);
    }
    cos_out[i] = c;
    sin_out[i] = s;
  }
}

void rope_apply(float* x, int dim, const float* cos_t, const float* sin_t) {
  const int half = dim / 2;
  for (int i = 0; i < half; ++i) {
    const float x1 = x[i], x2 = x[i + half];
    x[i] = x1 * cos_t[i] - x2 * sin_t[i];
    x[i + half] = x1 * sin_t[i] + x2 * cos_t[i];
  }
}

}  // namespace mm::kernels
