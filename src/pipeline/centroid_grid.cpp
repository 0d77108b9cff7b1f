#include "meshmosaic/pipeline/centroid_grid.h"

#include <algorithm>
#include <cmath>

namespace mm {

namespace {
constexpr int64_t kCellLimit = int64_t(1) << 20;  // 21 bits per axis in a key
}

CentroidGrid::CentroidGrid(double cell_size) : cell_size_(cell_size > 0 && std::isfinite(cell_size) ? cell_size : 1.0) {}

int64_t CentroidGrid::cell_coordinate(double x) const {
  const double c = std::floor(x / cell_size_);
  // Far-away or non-finite centroids share the outermost cells: still found, only slower.
  if (!(c > double(-kCellLimit))) return -kCellLimit;
  if (!(c < double(kCellLimit - 1))) return kCellLimit - 1;
  return static_cast<int64_t>(c);
}

uint64_t CentroidGrid::cell_key(int64_t x, int64_t y, int64_t z) {
  const auto part = [](int64_t v) { return static_cast<uint64_t>(v + kCellLimit) & ((uint64_t(1) << 21) - 1); };
  return part(x) << 42 | part(y) << 21 | part(z);
}

void CentroidGrid::add(int32_t face, const Vec3& centroid) {
  const uint64_t key = cell_key(cell_coordinate(centroid[0]), cell_coordinate(centroid[1]), cell_coordinate(centroid[2]));
  cells_[key].push_back(static_cast<uint32_t>(centroids_.size()));
  centroids_.emplace_back(face, centroid);
}

std::vector<int32_t> CentroidGrid::faces_in(const BoundingBox& box) const {
  std::vector<int32_t> faces;
  const auto take = [&](const std::vector<uint32_t>& entries) {
    for (uint32_t e : entries) {
      const Vec3& c = centroids_[e].second;
      if ((c.array() >= box.min.array()).all() && (c.array() <= box.max.array()).all()) faces.push_back(centroids_[e].first);
    }
  };
  int64_t lo[3], hi[3];
  double n_cells = 1;
  for (int a = 0; a < 3; ++a) {
    lo[a] = cell_coordinate(box.min[a]);
    hi[a] = cell_coordinate(box.max[a]);
    n_cells *= double(hi[a] - lo[a] + 1);
  }
  if (n_cells > double(cells_.size())) {
    for (const auto& [key, entries] : cells_) take(entries);  // a box larger than the occupied grid
  } else {
    for (int64_t x = lo[0]; x <= hi[0]; ++x)
      for (int64_t y = lo[1]; y <= hi[1]; ++y)
        for (int64_t z = lo[2]; z <= hi[2]; ++z) {
          const auto it = cells_.find(cell_key(x, y, z));
          if (it != cells_.end()) take(it->second);
        }
  }
  std::sort(faces.begin(), faces.end());
  return faces;
}

}  // namespace mm
