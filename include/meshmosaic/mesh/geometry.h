// Small exact geometric queries.
#pragma once

#include "meshmosaic/mesh/mesh.h"

namespace mm {

// The point of triangle (a, b, c) nearest to p (handles degenerate triangles).
Vec3 closest_point_on_triangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c);

}  // namespace mm
