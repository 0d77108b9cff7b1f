// Kernel throughput: GEMM GFLOP/s on the decoder's prefill shapes, matrix-vector GB/s against a
// STREAM-like read bandwidth, and the batched matrix-vector products' aggregate rate. Usage: bench_kernels [threads] [isa: as isa_name gives]
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "meshmosaic/kernels/kernels.h"
#include "meshmosaic/kernels/bandwidth.h"

using namespace mm::kernels;
using mm::DType;

static double now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

int main(int argc, char** argv) {
  const int threads = argc > 1 ? std::atoi(argv[1]) : 2;
  if (argc > 2) {
    Isa isa{};
    if (!isa_from_name(argv[2], &isa)) {
      std::fprintf(stderr, "bench_kernels: unknown instruction set '%s'\n", argv[2]);
      return 2;
    }
    set_isa(isa);
  }
  std::printf("isa %s, %d threads\n", isa_name(active_isa()), threads);

  const int shapes[][3] = {{4501, 1280, 1280}, {4501, 5120, 1280}, {4501, 1280, 5120}, {4501, 3840, 1280},
                           {257, 2560, 1280}, {60, 4501, 128}};
  for (const auto& s : shapes) {
    const int m = s[0], n = s[1], k = s[2];
    std::vector<float> x(size_t(m) * k, 0.01f), w(size_t(n) * k, 0.02f), y(size_t(m) * n);
    linear(x.data(), k, w.data(), k, nullptr, y.data(), n, m, n, k, threads);
    const int reps = 3;
    const double t0 = now();
    for (int r = 0; r < reps; ++r) linear(x.data(), k, w.data(), k, nullptr, y.data(), n, m, n, k, threads);
    const double dt = (now() - t0) / reps;
    std::printf("linear m=%5d n=%5d k=%5d  %8.2f ms  %7.1f GFLOP/s\n", m, n, k, dt * 1e3, 2.0 * m * n * k / dt * 1e-9);
  }

  const double bw = mm::kernels::measure_read_bandwidth(size_t(2) << 30, threads);
  std::printf("read bandwidth (STREAM-like, 2 GiB): %.2f GB/s\n", bw * 1e-9);
  // Matrix-vector products on every dtype: 16 matrices of (5120, 1280), far beyond the caches
  // (the decoding step's pattern), and one matrix of (512, 1280), resident in L2 (arithmetic only).
  for (DType dtype : {DType::f32, DType::f16, DType::bf16, DType::q8_0}) {
    const int n = 5120, k = 1280, n_mats = 16;
    const int64_t mat_bytes = int64_t(n) * dtype_row_bytes(dtype, k);
    std::vector<float> values(size_t(n) * k);
    for (size_t i = 0; i < values.size(); ++i) values[i] = 0.01f * float(int(i % 97) - 48);
    std::vector<unsigned char> w(size_t(mat_bytes) * n_mats);
    for (int i = 0; i < n_mats; ++i) f32_to_dtype(dtype, values.data(), int64_t(n) * k, w.data() + i * mat_bytes);
    std::vector<float> x(k, 1.0f), y(n);
    auto mat = [&](int i, int rows) { return Matrix{dtype, w.data() + i * mat_bytes, rows, k, k}; };
    for (int i = 0; i < n_mats; ++i) matvec(mat(i, n), x.data(), nullptr, y.data(), threads);
    int reps = 5;
    double t0 = now();
    for (int r = 0; r < reps; ++r) {
      for (int i = 0; i < n_mats; ++i) matvec(mat(i, n), x.data(), nullptr, y.data(), threads);
    }
    double dt = (now() - t0) / reps;
    const double gbs = double(mat_bytes) * n_mats / dt;
    reps = 2000;
    t0 = now();
    for (int r = 0; r < reps; ++r) matvec(mat(0, 512), x.data(), nullptr, y.data(), threads);
    const double dt_l2 = (now() - t0) / reps;
    std::printf("matvec %-4s 16 x (%d, %d): %6.2f GB/s = %.2f of the read bandwidth, %6.1f Gelem/s; in L2 (512, %d): %6.1f Gelem/s\n",
                dtype_name(dtype), n, k, gbs * 1e-9, gbs / bw, double(n) * k * n_mats / dt * 1e-9, k,
                512.0 * k / dt_l2 * 1e-9);
    // The same matrices against a batch of vectors (sequences decoded together): one weight read
    // for all of them, so the aggregate rate grows until the arithmetic is the limit.
    std::string line = std::string("matvec_batch ") + dtype_name(dtype) + " vectors/s relative to batch 1:";
    double single = 0;
    for (int batch : {1, 2, 4, 8, 16}) {
      const size_t nb = static_cast<size_t>(batch);
      // 64-byte aligned, as the decoder's activations are.
      std::vector<AlignedArray<float>> xb(nb), yb(nb);
      std::vector<const float*> xs;
      std::vector<float*> ys;
      for (int b = 0; b < batch; ++b) {
        xb[b] = aligned_array<float>(size_t(k));
        std::fill(xb[b].get(), xb[b].get() + k, 1.0f);
        yb[b] = aligned_array<float>(size_t(n));
        xs.push_back(xb[b].get());
        ys.push_back(yb[b].get());
      }
      for (int i = 0; i < n_mats; ++i) matvec_batch(mat(i, n), batch, xs.data(), nullptr, ys.data(), threads);
      reps = 3;
      t0 = now();
      for (int r = 0; r < reps; ++r) {
        for (int i = 0; i < n_mats; ++i) matvec_batch(mat(i, n), batch, xs.data(), nullptr, ys.data(), threads);
      }
      const double per_vector = (now() - t0) / reps / batch;
      if (batch == 1) single = per_vector;
      char buf[64];
      std::snprintf(buf, sizeof(buf), " %d: %.2fx", batch, single / per_vector);
      line += buf;
    }
    std::printf("%s\n", line.c_str());
  }
  // Single-query attention over the KV cache dtypes at DeepMesh's head shape (10 heads of 128),
  // 2000 keys, 16 layers of caches (far beyond the caches): one decoding step's self-attention.
  for (DType dtype : {DType::f32, DType::f16, DType::q8_0}) {
    const int n_head = 10, head_dim = 128, n_kv = 2000, n_layers = 16;
    const int64_t n = int64_t(n_head) * n_kv * head_dim, bytes = dtype_row_bytes(dtype, n);
    std::vector<float> values(static_cast<size_t>(n));
    for (size_t i = 0; i < values.size(); ++i) values[i] = 0.01f * float(int(i % 97) - 48);
    std::vector<unsigned char> kv(size_t(bytes) * 2 * n_layers);  // (n_layers, k | v, n_head, n_kv, head_dim)
    for (int i = 0; i < 2 * n_layers; ++i) f32_to_dtype(dtype, values.data(), n, kv.data() + i * bytes);
    std::vector<float> q(size_t(n_head) * head_dim, 0.3f), out(q.size());
    AttentionArgs a;
    a.n_q = 1;
    a.n_kv = n_kv;
    a.n_head = n_head;
    a.head_dim = head_dim;
    a.scale = 0.1f;
    a.causal = true;
    a.kv_dtype = dtype;
    a.q = q.data();
    a.q_row = a.out_row = n_head * head_dim;
    a.q_head = a.out_head = a.k_row = a.v_row = head_dim;
    a.k_head = a.v_head = int64_t(n_kv) * head_dim;
    a.out = out.data();
    auto step = [&](int layer_threads) {
      for (int l = 0; l < n_layers; ++l) {
        a.k = kv.data() + 2 * l * bytes;
        a.v = kv.data() + (2 * l + 1) * bytes;
        attention(a, layer_threads);
      }
    };
    for (int t : {1, threads}) {
      double best = 1e30;
      for (int r = 0; r < 7; ++r) {
        const double t0 = now();
        step(t);
        best = std::min(best, now() - t0);
      }
      std::printf("attention KV %-4s (%d heads x %d, %d keys) x %d layers, %d thread(s): %6.2f GB/s, %5.2f ns a key and head\n",
                  dtype_name(dtype), n_head, head_dim, n_kv, n_layers, t, 2.0 * bytes * n_layers / best * 1e-9,
                  best / n_layers / n_head / n_kv * 1e9);
    }
  }
  return 0;
}
