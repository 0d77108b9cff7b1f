#include "meshmosaic/kernels/bandwidth.h"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <new>

#include "internal.h"

namespace mm::kernels {

namespace {

// Lane sum in unsigned arithmetic (_mm512_reduce_add_epi32 adds as signed int: overflow is UB).
template <size_t N>
uint32_t sum_lanes(const uint32_t (&lanes)[N]) {
  uint32_t t = 0;
  for (uint32_t v : lanes) t += v;
  return t;
}

// Integer sums: any bit pattern (weights included) is read at full speed, without the slow paths
// floating-point adds take on subnormal or non-finite values. Three forms, none of which is always
// the fastest on these VMs (the host's memory changes its behaviour from minute to minute): one
// stream with eight accumulators, and four streams side by side (as four rows of a matrix, two
// accumulators each), with or without a software prefetch 2 KiB ahead. n is a multiple of 1024.
constexpr size_t kStreamPrefetch = 2048 / sizeof(int32_t);

template <int kStreams, bool kPrefetch>
MM_TARGET_AVX512 uint32_t sum_avx512(const int32_t* p, size_t n) {
  constexpr int kPer = 8 / kStreams;  // accumulators per stream, 16 ints each
  const size_t q = n / kStreams;
  __m512i a[8];
  for (__m512i& x : a) x = _mm512_setzero_si512();
  for (size_t i = 0; i < q; i += 16 * kPer) {
    for (int r = 0; r < kStreams; ++r) {
      const int32_t* s = p + r * q + i;
      for (int c = 0; c < kPer; ++c) {
        if constexpr (kPrefetch) _mm_prefetch(reinterpret_cast<const char*>(s + kStreamPrefetch + 16 * c), _MM_HINT_T0);
        a[r * kPer + c] = _mm512_add_epi32(a[r * kPer + c], _mm512_load_si512(s + 16 * c));
      }
    }
  }
  for (int r = 1; r < 8; ++r) a[0] = _mm512_add_epi32(a[0], a[r]);
  alignas(64) uint32_t lanes[16];
  _mm512_store_si512(lanes, a[0]);
  return sum_lanes(lanes);
}

template <int kStreams, bool kPrefetch>
MM_TARGET_AVX2 uint32_t sum_avx2(const int32_t* p, size_t n) {
  constexpr int kPer = 8 / kStreams;  // accumulators per stream, 8 ints each
  const size_t q = n / kStreams;
  __m256i a[8];
  for (__m256i& x : a) x = _mm256_setzero_si256();
  for (size_t i = 0; i < q; i += 8 * kPer) {
    for (int r = 0; r < kStreams; ++r) {
      const int32_t* s = p + r * q + i;
      for (int c = 0; c < kPer; ++c) {
        // One prefetch per 64-byte line: every other 32-byte load.
        if constexpr (kPrefetch) {
          if (c % 2 == 0) _mm_prefetch(reinterpret_cast<const char*>(s + kStreamPrefetch + 8 * c), _MM_HINT_T0);
        }
        const __m256i v = _mm256_load_si256(reinterpret_cast<const __m256i*>(s + 8 * c));
        a[r * kPer + c] = _mm256_add_epi32(a[r * kPer + c], v);
      }
    }
  }
  for (int r = 1; r < 8; ++r) a[0] = _mm256_add_epi32(a[0], a[r]);
  alignas(32) uint32_t lanes[8];
  _mm256_store_si256(reinterpret_cast<__m256i*>(lanes), a[0]);
  return sum_lanes(lanes);
}

uint32_t sum_portable(const int32_t* p, size_t n) {
  uint32_t s[16] = {};
  for (size_t i = 0; i + 16 <= n; i += 16) {
    for (int l = 0; l < 16; ++l) s[l] += static_cast<uint32_t>(p[i + l]);
  }
  return sum_lanes(s);
}

// Form 0: one stream; 1: four streams; 2: four streams with the prefetch.
uint32_t sum_in_form(Isa isa, int form, const int32_t* p, size_t n) {
  if (has_avx512(isa)) {
    return form == 0 ? sum_avx512<1, false>(p, n) : form == 1 ? sum_avx512<4, false>(p, n) : sum_avx512<4, true>(p, n);
  }
  if (isa == Isa::avx2) {
    return form == 0 ? sum_avx2<1, false>(p, n) : form == 1 ? sum_avx2<4, false>(p, n) : sum_avx2<4, true>(p, n);
  }
  return sum_portable(p, n);
}

}  // namespace

double measure_read_bandwidth(size_t bytes, int n_threads, int reps) {
  const size_t n = std::max<size_t>(bytes / sizeof(float), 1 << 20) & ~size_t(1023);
  struct Free {
    void operator()(float* p) const { ::operator delete[](p, std::align_val_t(64)); }
  };
  std::unique_ptr<float[], Free> buf(new (std::align_val_t(64)) float[n]);
#pragma omp parallel num_threads(n_threads)
  {
    int64_t b, e;
    detail::split_range(int64_t(n), omp_get_num_threads(), omp_get_thread_num(), 1024, &b, &e);
    for (int64_t i = b; i < e; ++i) buf[i] = 1.0f;  // first touch by the reading thread
  }
  return measure_read_bandwidth_of(buf.get(), n * sizeof(float), n_threads, reps);
}

double measure_read_bandwidth_of(const void* data, size_t bytes, int n_threads, int reps) {
  // Whole 4 KiB blocks from the first 64-byte boundary: the kernels use aligned loads.
  const auto first = (reinterpret_cast<uintptr_t>(data) + 63) & ~uintptr_t(63);
  const size_t skip = first - reinterpret_cast<uintptr_t>(data);
  const size_t n = bytes > skip ? ((bytes - skip) / sizeof(float)) & ~size_t(1023) : 0;
  if (n == 0) return 0.0;
  const auto* base = reinterpret_cast<const int32_t*>(first);
  const Isa isa = active_isa();
  volatile uint32_t sink = 0;  // unsigned: the sums wrap
  double best = 0.0;
  // The portable sum has one form.
  const int n_forms = isa == Isa::portable ? 1 : 3;
  for (int r = 0; r < reps; ++r) {
    for (int form = 0; form < n_forms; ++form) {
      const auto t0 = std::chrono::steady_clock::now();
      uint32_t total = 0;
#pragma omp parallel num_threads(n_threads) reduction(+ : total)
      {
        int64_t b, e;
        detail::split_range(int64_t(n), omp_get_num_threads(), omp_get_thread_num(), 1024, &b, &e);
        total += sum_in_form(isa, form, base + b, size_t(e - b));
      }
      const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      sink = sink + total;
      best = std::max(best, double(n) * sizeof(float) / dt);
    }
  }
  return best;
}

namespace {

// `iterations` steps of 12 independent FMA chains (enough to cover the FMA latency on two
// pipes); returns a value that depends on all of them, so nothing is optimised away.
MM_TARGET_AVX512 float fma_chains_avx512(int64_t iterations) {
  __m512 a[12];
  for (int i = 0; i < 12; ++i) a[i] = _mm512_set1_ps(0.001f * float(i));
  const __m512 m = _mm512_set1_ps(0.999999f), c = _mm512_set1_ps(1e-7f);
  for (int64_t it = 0; it < iterations; ++it)
    for (int i = 0; i < 12; ++i) a[i] = _mm512_fmadd_ps(a[i], m, c);
  __m512 s = a[0];
  for (int i = 1; i < 12; ++i) s = _mm512_add_ps(s, a[i]);
  return _mm512_reduce_add_ps(s);
}

MM_TARGET_AVX2 float fma_chains_avx2(int64_t iterations) {
  __m256 a[12];
  for (int i = 0; i < 12; ++i) a[i] = _mm256_set1_ps(0.001f * float(i));
  const __m256 m = _mm256_set1_ps(0.999999f), c = _mm256_set1_ps(1e-7f);
  for (int64_t it = 0; it < iterations; ++it)
    for (int i = 0; i < 12; ++i) a[i] = _mm256_fmadd_ps(a[i], m, c);
  __m256 s = a[0];
  for (int i = 1; i < 12; ++i) s = _mm256_add_ps(s, a[i]);
  return detail::hsum256(s);
}

}  // namespace

double measure_fma_rate(int n_threads, int reps) {
  const Isa isa = active_isa();
  const int lanes = has_avx512(isa) ? 16 : isa == Isa::avx2 ? 8 : 1;
  constexpr int64_t kIterations = int64_t(1) << 23;
  const int nt = std::max(1, n_threads);
  double best = 0.0;
  volatile float sink = 0.0f;
  for (int r = 0; r < std::max(1, reps); ++r) {
    const auto t0 = std::chrono::steady_clock::now();
#pragma omp parallel num_threads(nt)
    {
      float v = 0.0f;
      if (has_avx512(isa)) {
        v = fma_chains_avx512(kIterations);
      } else if (isa == Isa::avx2) {
        v = fma_chains_avx2(kIterations);
      } else {
        float a[12];
        for (int i = 0; i < 12; ++i) a[i] = 0.001f * float(i);
        for (int64_t it = 0; it < kIterations / 8; ++it)
          for (float& x : a) x = std::fma(x, 0.999999f, 1e-7f);
        for (float x : a) v += x;
      }
#pragma omp critical
      sink = sink + v;
    }
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const double flops = 2.0 * 12 * lanes * double(isa == Isa::portable ? kIterations / 8 : kIterations) * nt;
    best = std::max(best, flops / seconds);
  }
  return best;
}

}  // namespace mm::kernels
