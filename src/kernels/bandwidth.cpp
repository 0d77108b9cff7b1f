#include "meshmosaic/kernels/bandwidth.h"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <memory>
#include <new>

#include "internal.h"

namespace mm::kernels {

namespace {

MM_TARGET_AVX512 float sum_avx512(const float* p, size_t n) {
  __m512 a0 = _mm512_setzero_ps(), a1 = a0, a2 = a0, a3 = a0, a4 = a0, a5 = a0, a6 = a0, a7 = a0;
  for (size_t i = 0; i + 128 <= n; i += 128) {
    a0 = _mm512_add_ps(a0, _mm512_load_ps(p + i));
    a1 = _mm512_add_ps(a1, _mm512_load_ps(p + i + 16));
    a2 = _mm512_add_ps(a2, _mm512_load_ps(p + i + 32));
    a3 = _mm512_add_ps(a3, _mm512_load_ps(p + i + 48));
    a4 = _mm512_add_ps(a4, _mm512_load_ps(p + i + 64));
    a5 = _mm512_add_ps(a5, _mm512_load_ps(p + i + 80));
    a6 = _mm512_add_ps(a6, _mm512_load_ps(p + i + 96));
    a7 = _mm512_add_ps(a7, _mm512_load_ps(p + i + 112));
  }
  a0 = _mm512_add_ps(_mm512_add_ps(_mm512_add_ps(a0, a1), _mm512_add_ps(a2, a3)),
                     _mm512_add_ps(_mm512_add_ps(a4, a5), _mm512_add_ps(a6, a7)));
  return _mm512_reduce_add_ps(a0);
}

MM_TARGET_AVX2 float sum_avx2(const float* p, size_t n) {
  __m256 a0 = _mm256_setzero_ps(), a1 = a0, a2 = a0, a3 = a0, a4 = a0, a5 = a0, a6 = a0, a7 = a0;
  for (size_t i = 0; i + 64 <= n; i += 64) {
    a0 = _mm256_add_ps(a0, _mm256_load_ps(p + i));
    a1 = _mm256_add_ps(a1, _mm256_load_ps(p + i + 8));
    a2 = _mm256_add_ps(a2, _mm256_load_ps(p + i + 16));
    a3 = _mm256_add_ps(a3, _mm256_load_ps(p + i + 24));
    a4 = _mm256_add_ps(a4, _mm256_load_ps(p + i + 32));
    a5 = _mm256_add_ps(a5, _mm256_load_ps(p + i + 40));
    a6 = _mm256_add_ps(a6, _mm256_load_ps(p + i + 48));
    a7 = _mm256_add_ps(a7, _mm256_load_ps(p + i + 56));
  }
  a0 = _mm256_add_ps(_mm256_add_ps(_mm256_add_ps(a0, a1), _mm256_add_ps(a2, a3)),
                     _mm256_add_ps(_mm256_add_ps(a4, a5), _mm256_add_ps(a6, a7)));
  return detail::hsum256(a0);
}

float sum_portable(const float* p, size_t n) {
  float s[16] = {};
  for (size_t i = 0; i + 16 <= n; i += 16) {
    for (int l = 0; l < 16; ++l) s[l] += p[i + l];
  }
  float t = 0;
  for (float v : s) t += v;
  return t;
}

}  // namespace

double measure_read_bandwidth(size_t bytes, int n_threads, int reps) {
  const size_t n = std::max<size_t>(bytes / sizeof(float), 1 << 20) & ~size_t(1023);
  struct Free {
    void operator()(float* p) const { ::operator delete[](p, std::align_val_t(64)); }
  };
  std::unique_ptr<float[], Free> buf(new (std::align_val_t(64)) float[n]);
  const Isa isa = active_isa();
  volatile float sink = 0.0f;
  double best = 0.0;
#pragma omp parallel num_threads(n_threads)
  {
    int64_t b, e;
    detail::split_range(int64_t(n), omp_get_num_threads(), omp_get_thread_num(), 1024, &b, &e);
    for (int64_t i = b; i < e; ++i) buf[i] = 1.0f;  // first touch by the reading thread
  }
  for (int r = 0; r < reps; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    float total = 0.0f;
#pragma omp parallel num_threads(n_threads) reduction(+ : total)
    {
      int64_t b, e;
      detail::split_range(int64_t(n), omp_get_num_threads(), omp_get_thread_num(), 1024, &b, &e);
      const float* p = buf.get() + b;
      const size_t len = size_t(e - b);
      total += isa == Isa::avx512 ? sum_avx512(p, len) : isa == Isa::avx2 ? sum_avx2(p, len) : sum_portable(p, len);
    }
    const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    sink = sink + total;
    best = std::max(best, double(n) * sizeof(float) / dt);
  }
  return best;
}

}  // namespace mm::kernels
