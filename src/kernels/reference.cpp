#include "meshmosaic/kernels/reference.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace mm::kernels::ref {

void linear(const float* x, const float* w, const float* bias, float* y, int m, int n, int k) {
  for (int i = 0; i < m; ++i) {
    for (int j = 0; j < n; ++j) {
      double s = bias ? bias[j] : 0.0;
      for (int t = 0; t < k; ++t) s += static_cast<double>(x[int64_t(i) * k + t]) * w[int64_t(j) * k + t];
      y[int64_t(i) * n + j] = static_cast<float>(s);
    }
  }
}

void gemm_nn(const float* a, const float* b, float* c, int m, int n, int k) {
  for (int i = 0; i < m; ++i) {
    for (int j = 0; j < n; ++j) {
      double s = 0.0;
      for (int t = 0; t < k; ++t) s += static_cast<double>(a[int64_t(i) * k + t]) * b[int64_t(t) * n + j];
      c[int64_t(i) * n + j] = static_cast<float>(s);
    }
  }
}

void rmsnorm(const float* x, const float* weight, float* y, int m, int n, float eps) {
  for (int i = 0; i < m; ++i) {
    const float* xr = x + int64_t(i) * n;
    double ss = 0.0;
    for (int j = 0; j < n; ++j) ss += double(xr[j]) * xr[j];
    const double inv = 1.0 / std::sqrt(ss / n + eps);
    for (int j = 0; j < n; ++j) y[int64_t(i) * n + j] = static_cast<float>(xr[j] * inv * weight[j]);
  }
}

void layernorm(const float* x, const float* weight, const float* bias, float* y, int m, int n,
               float eps) {
  for (int i = 0; i < m; ++i) {
    const float* xr = x + int64_t(i) * n;
    double mean = 0.0;
    for (int j = 0; j < n; ++j) mean += xr[j];
    mean /= n;
    double var = 0.0;
    for (int j = 0; j < n; ++j) var += (xr[j] - mean) * (xr[j] - mean);
    var /= n;
    const double inv = 1.0 / std::sqrt(var + eps);
    for (int j = 0; j < n; ++j) {
      y[int64_t(i) * n + j] = static_cast<float>((xr[j] - mean) * inv * weight[j] + bias[j]);
    }
  }
}

void softmax(float* x, int n) {
  double mx = x[0];
  for (int j = 1; j < n; ++j) mx = std::max<double>(mx, x[j]);
  double sum = 0.0;
  std::vector<double> e(n);
  for (int j = 0; j < n; ++j) {
    e[j] = std::exp(x[j] - mx);
    sum += e[j];
  }
  for (int j = 0; j < n; ++j) x[j] = static_cast<float>(e[j] / sum);
}

void silu(float* x, int64_t n) {
  for (int64_t j = 0; j < n; ++j) x[j] = static_cast<float>(x[j] / (1.0 + std::exp(-double(x[j]))));
}

void gelu(float* x, int64_t n) {
  for (int64_t j = 0; j < n; ++j) {
    x[j] = static_cast<float>(0.5 * x[j] * (1.0 + std::erf(double(x[j]) / std::sqrt(2.0))));
  }
}

void rope_apply(float* x, int dim, const float* cos_t, const float* sin_t) {
  const int half = dim / 2;
  for (int i = 0; i < half; ++i) {
    const double x1 = x[i], x2 = x[i + half];
    x[i] = static_cast<float>(x1 * cos_t[i] - x2 * sin_t[i]);
    x[i + half] = static_cast<float>(x1 * sin_t[i] + x2 * cos_t[i]);
  }
}

namespace {

// Element i of a key or value buffer (f32, f16 or q8_0).
double kv_at(const AttentionArgs& a, const void* base, int64_t i) {
  if (a.kv_dtype == DType::f16) return f16_to_f32(static_cast<const uint16_t*>(base)[i]);
  if (a.kv_dtype == DType::q8_0) {
    const BlockQ8_0& b = static_cast<const BlockQ8_0*>(base)[i / kQ8Block];
    return double(f16_to_f32(b.d)) * b.qs[i % kQ8Block];
  }
  return static_cast<const float*>(base)[i];
}

}  // namespace

void attention(const AttentionArgs& a) {
  std::vector<double> s(a.n_kv);
  for (int h = 0; h < a.n_head; ++h) {
    for (int i = 0; i < a.n_q; ++i) {
      const float* q = a.q + i * a.q_row + h * a.q_head;
      const int n_vis = a.causal ? std::min(a.n_kv, i + (a.n_kv - a.n_q) + 1) : a.n_kv;
      double mx = -INFINITY;
      for (int j = 0; j < n_vis; ++j) {
        const int64_t k0 = j * a.k_row + h * a.k_head;
        double d = 0.0;
        for (int t = 0; t < a.head_dim; ++t) d += double(q[t]) * kv_at(a, a.k, k0 + t);
        s[j] = d * a.scale;
        mx = std::max(mx, s[j]);
      }
      double sum = 0.0;
      for (int j = 0; j < n_vis; ++j) {
        s[j] = std::exp(s[j] - mx);
        sum += s[j];
      }
      float* o = a.out + i * a.out_row + h * a.out_head;
      for (int t = 0; t < a.head_dim; ++t) {
        double acc = 0.0;
        for (int j = 0; j < n_vis; ++j) acc += s[j] * kv_at(a, a.v, j * a.v_row + h * a.v_head + t);
        o[t] = static_cast<float>(acc / sum);
      }
    }
  }
}

void matvec_q8_0(const BlockQ8_0* w, int n, int k, const float* x, float* y) {
  const int nb = k / kQ8Block;
  std::vector<float> dx(static_cast<size_t>(nb));
  std::vector<int> qx(static_cast<size_t>(k));
  for (int b = 0; b < nb; ++b) {
    float amax = 0.0f;
    for (int i = 0; i < kQ8Block; ++i) amax = std::max(amax, std::fabs(x[b * kQ8Block + i]));
    dx[b] = amax / 127.0f;
    for (int i = 0; i < kQ8Block; ++i) {
      qx[b * kQ8Block + i] = dx[b] == 0.0f ? 0 : static_cast<int>(std::nearbyint(x[b * kQ8Block + i] * (1.0f / dx[b])));
    }
  }
  for (int r = 0; r < n; ++r) {
    double s = 0.0;
    for (int b = 0; b < nb; ++b) {
      const BlockQ8_0& blk = w[int64_t(r) * nb + b];
      long dot = 0;
      for (int i = 0; i < kQ8Block; ++i) dot += long(blk.qs[i]) * qx[b * kQ8Block + i];
      s += double(f16_to_f32(blk.d)) * dx[b] * double(dot);
    }
    y[r] = static_cast<float>(s);
  }
}

void matvec_bf16_dot(const uint16_t* w, int n, int k, const float* x, float* y) {
  auto value = [](uint16_t h) {
    const float v = bf16_to_f32(h);
    return std::fabs(v) < 1.17549435e-38f ? 0.0 : double(v);
  };
  for (int r = 0; r < n; ++r) {
    double s = 0.0;
    for (int p = 0; p < k; ++p) s += value(w[int64_t(r) * k + p]) * value(f32_to_bf16(x[p]));
    y[r] = static_cast<float>(s);
  }
}

}  // namespace mm::kernels::ref
