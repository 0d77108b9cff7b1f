// What meshmosaic-render draws: a mesh, or a point cloud as its points.
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/mesh/point_cloud.h"
#include "meshmosaic/render/render.h"

namespace mm {

Result<Mesh> read_render_input(const std::string& path) {
  MM_ASSIGN_OR_RETURN(const bool is_cloud, is_point_cloud_file(path));
  if (!is_cloud) return read_mesh(path);
  MM_ASSIGN_OR_RETURN(PointCloud cloud, read_point_cloud(path));
  Mesh mesh;
  mesh.vertices = std::move(cloud.points);
  mesh.vertex_colors = std::move(cloud.colors);
  return mesh;
}

}  // namespace mm
