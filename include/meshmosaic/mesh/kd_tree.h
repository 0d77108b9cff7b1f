// A k-d tree over a list of points (nanoflann), for the neighbour searches of the mesh and
// pipeline modules: `PointKdTree tree(3, PointList{points}, ...); tree.buildIndex();`.
#pragma once

#include <nanoflann.hpp>

#include <vector>

#include "meshmosaic/mesh/mesh.h"

namespace mm {

// The points are not copied: they must outlive the tree.
struct PointList {
  const std::vector<Vec3>& points;  // (n, 3)
  size_t kdtree_get_point_count() const { return points.size(); }
  double kdtree_get_pt(size_t i, size_t dim) const { return points[i][dim]; }
  template <class Box>
  bool kdtree_get_bbox(Box&) const { return false; }
};
using PointKdTree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, PointList>, PointList, 3, uint32_t>;

}  // namespace mm
