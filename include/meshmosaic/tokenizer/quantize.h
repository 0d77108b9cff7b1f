// DeepMesh quantization of [-1, 1] into 512 cells (spec A.2), bit-exact with NumPy.
#pragma once

#include <cmath>
#include <cstdint>

#include "meshmosaic/mesh/mesh.h"
#include "meshmosaic/tokenizer/vocab.h"

namespace mm {

// q = rint(((t - (-1)) / 2) * n - 0.5) in double, in that order, rounding half to even (the
// default FP environment; never std::round), then clamped to [0, n-1]. NaN maps to 0 (NumPy's
// int32 cast gives INT_MIN, which the clip raises to 0); +inf and values >= 1 map to n-1.
inline int32_t discretize(double t, int32_t n = vocab::quant_levels) {
  double s = (t - (-1.0)) / 2.0;
  s *= static_cast<double>(n);
  s -= 0.5;
  const double r = std::nearbyint(s);
  if (!(r >= 0.0)) return 0;
  if (r >= static_cast<double>(n - 1)) return n - 1;
  return static_cast<int32_t>(r);
}

inline GridCoord discretize(const Vec3& p, int32_t n = vocab::quant_levels) {
  return {discretize(p.x(), n), discretize(p.y(), n), discretize(p.z(), n)};
}

// Cell centre in float32: ((k + 0.5) / n) * 2 + (-1), every step in float32 (exact for the
// integer range the decoder can produce), no clamping.
inline float undiscretize(int32_t k, int32_t n = vocab::quant_levels) {
  float t = static_cast<float>(k);
  t += 0.5f;
  t /= static_cast<float>(n);
  return t * 2.0f + (-1.0f);
}

inline Vec3 undiscretize(const GridCoord& k, int32_t n = vocab::quant_levels) {
  return {static_cast<double>(undiscretize(k[0], n)), static_cast<double>(undiscretize(k[1], n)),
          static_cast<double>(undiscretize(k[2], n))};
}

}  // namespace mm
