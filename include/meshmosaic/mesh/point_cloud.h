// Point clouds, as scanners and DeepMesh/MeshAnything take them: a PLY with vertices and no faces,
// `.xyz` and `.pts` text (x y z [nx ny nz]), and NumPy `.npy` arrays (N x 3 or N x 6, float32 or
// float64). Normals are estimated when the file has none.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "meshmosaic/core/status.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/mesh/mesh.h"

namespace mm {

struct PointCloud {
  std::vector<Vec3> points;   // (n_points, 3)
  std::vector<Vec3> normals;  // empty, or (n_points, 3), unit length
  std::vector<Rgb> colors;    // empty, or (n_points, 3)
};

// A path names a point cloud when its format holds only points (.xyz .pts .npy), or when it is
// a PLY file whose vertex element comes with no face element (the file is read to tell).
bool is_point_cloud_format(MeshFormat format);
Result<bool> is_point_cloud_file(const std::string& path);

// Errors (bad_input, "<path>: <problem>"): the mesh readers' (NaN or infinite values, truncation,
// counts larger than the file), a .npy header that is malformed or of another dtype, byte order
// or shape, a .pts count that does not match, no points, normals of zero length.
Result<PointCloud> read_point_cloud(const std::string& path, const ReadOptions& options = {});
// The same on bytes in memory; `format` is ply, xyz, pts or npy.
Result<PointCloud> read_point_cloud_data(std::string_view data, MeshFormat format, const std::string& name,
                                         const ReadOptions& options = {});

// Normals from the `k` nearest neighbours of each point (the direction of least variance), made
// consistent along a minimum spanning tree of the neighbour graph (each step keeps the sign that
// agrees best with the neighbour it comes from) and turned outwards per connected part (the point
// farthest from the part's centre points away from it). Deterministic at any thread count.
void estimate_normals(PointCloud& cloud, int k = 16);

// Each point as a surface element, so that what samples or measures a surface works on points:
// an equilateral triangle centred on the point in its tangent plane, wound counter-clockwise seen
// from its normal's side, of area pi r^2 / k for the distance r to its k-th nearest neighbour (the
// share of the surface around it). Face i stands for point i; needs normals.
Mesh surface_elements(const PointCloud& cloud, int k = 8);

}  // namespace mm
