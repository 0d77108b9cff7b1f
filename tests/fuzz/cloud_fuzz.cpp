// The point cloud readers (mesh/point_cloud.h): the first byte picks the format (xyz, pts, npy,
// ply), the rest is the file; a cloud read is finite with unit normals, and normals estimated on
// it stay finite. Within the mesh readers' budget.
#include <cmath>
#include <cstdlib>

#include "fuzz_budget.h"
#include "meshmosaic/mesh/point_cloud.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  mm::fuzz::install_hooks();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const mm::MeshFormat formats[] = {mm::MeshFormat::xyz, mm::MeshFormat::pts, mm::MeshFormat::npy, mm::MeshFormat::ply};
  const mm::MeshFormat format = formats[data[0] % 4];
  const std::string_view bytes(reinterpret_cast<const char*>(data) + 1, size - 1);
  mm::fuzz::PeakScope scope;
  {
    auto cloud = mm::read_point_cloud_data(bytes, format, "input");
    if (!cloud.ok()) {
      mm::fuzz::check_message(cloud.status().message());
    } else {
      for (const mm::Vec3& p : cloud->points)
        if (!p.allFinite()) std::abort();
      for (const mm::Vec3& n : cloud->normals)
        if (!(std::abs(n.norm() - 1) < 1e-9)) std::abort();
      if (cloud->points.size() <= 2000) {  // the estimate's cost grows with the points, not the bytes
        mm::estimate_normals(*cloud);
        for (const mm::Vec3& n : cloud->normals)
          if (!n.allFinite()) std::abort();
      }
    }
  }
  mm::fuzz::check_budget("read_point_cloud_data", scope.growth(), size, mm::kReadBudgetPerByte, mm::kReadBudgetSlack);
  return 0;
}
