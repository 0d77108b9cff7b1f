// "Lower" along the up axis (--up: 0 x, 1 y, 2 z), one rule for the segmentation (where a split
// starts) and the patch order (which patch comes first): the up coordinate first, ties broken by
// the other two axes in x, y, z order. Internal to src/pipeline.
#pragma once

#include <array>

#include "meshmosaic/mesh/mesh.h"

namespace mm {

// p's coordinates in comparison order; "lower" is the lexicographic order of these keys.
inline std::array<double, 3> height_key(const Vec3& p, int up_axis) {
  return {p[up_axis], p[up_axis == 0 ? 1 : 0], p[up_axis == 2 ? 1 : 2]};
}

inline bool lower_point(const Vec3& a, const Vec3& b, int up_axis) {
  return height_key(a, up_axis) < height_key(b, up_axis);
}

}  // namespace mm
