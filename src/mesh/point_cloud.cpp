#include "meshmosaic/mesh/point_cloud.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <functional>
#include <numeric>
#include <queue>
#include <tuple>

#include "io_common.h"
#include "meshmosaic/mesh/kd_tree.h"

namespace mm {

namespace {

Status cloud_error(const std::string& path, const std::string& what) { return input_error(path + ": " + what); }

// `.xyz` and `.pts`: one point per line, 3 or 6 numbers (x y z [nx ny nz]); `.pts` may start with
// a line holding the number of points. Empty lines and lines starting with '#' are skipped.
Status read_text_cloud(const std::string& path, std::string_view text, bool pts, PointCloud& cloud,
                       const ReadOptions& options) {
  mesh_io::TextCursor cursor(text);
  std::string_view line, words[7];
  int64_t declared = -1;
  int columns = 0;  // of the first point line; every other must have as many
  while (cursor.next_line(line)) {
    const size_t n = mesh_io::split_words(line, words, 7);
    if (n == 0 || words[0].front() == '#') continue;
    if (pts && declared < 0 && cloud.points.empty() && n == 1) {
      if (!mesh_io::parse_int64(words[0], declared) || declared < 0)
        return cloud_error(path, "line " + std::to_string(cursor.line()) + ": malformed point count '" +
                                     printable(words[0]) + "'");
      // Each point takes 6 bytes at least ("0 0 0\n"): a count the rest cannot hold is refused.
      if (static_cast<uint64_t>(declared) > (text.size() - cursor.offset()) / 6 + 1)
        return cloud_error(path, "declares " + std::to_string(declared) + " points, more than the file holds");
      cloud.points.reserve(static_cast<size_t>(declared));
      continue;
    }
    if (n != 3 && n != 6)
      return cloud_error(path, "line " + std::to_string(cursor.line()) + ": expected 3 or 6 numbers (x y z [nx ny nz]), got " +
                                   (n > 6 ? "more" : std::to_string(n)));
    if (columns == 0) columns = static_cast<int>(n);
    if (static_cast<int>(n) != columns)
      return cloud_error(path, "line " + std::to_string(cursor.line()) + ": " + std::to_string(n) +
                                   " numbers where the first point had " + std::to_string(columns));
    double v[6];
    for (size_t a = 0; a < n; ++a)
      if (!mesh_io::parse_double(words[a], v[a]))
        return cloud_error(path, "line " + std::to_string(cursor.line()) + ": " + mesh_io::number_problem(words[a]));
    if (cloud.points.size() >= options.max_elements) return cloud_error(path, "too many points");
    cloud.points.emplace_back(v[0], v[1], v[2]);
    if (n == 6) cloud.normals.emplace_back(v[3], v[4], v[5]);
  }
  if (declared >= 0 && static_cast<size_t>(declared) != cloud.points.size())
    return cloud_error(path, "declares " + std::to_string(declared) + " points but holds " +
                                 std::to_string(cloud.points.size()));
  return {};
}

// NumPy .npy, format versions 1 to 3: a little-endian float32 or float64 array of shape (N, 3)
// or (N, 6), in C or Fortran order.
Status read_npy(const std::string& path, std::string_view data, PointCloud& cloud, const ReadOptions& options) {
  if (data.size() < 10 || data.substr(0, 6) != "\x93NUMPY") return cloud_error(path, "not a .npy file (wrong magic)");
  const uint8_t major = static_cast<uint8_t>(data[6]);
  size_t header_length = 0, header_start = 0;
  if (major == 1) {
    header_length = static_cast<uint8_t>(data[8]) | (static_cast<size_t>(static_cast<uint8_t>(data[9])) << 8);
    header_start = 10;
  } else if (major == 2 || major == 3) {
    if (data.size() < 12) return cloud_error(path, "truncated .npy header");
    uint32_t length;
    std::memcpy(&length, data.data() + 8, 4);
    header_length = length;
    header_start = 12;
  } else {
    return cloud_error(path, ".npy format version " + std::to_string(major) + " (1 to 3 are read)");
  }
  if (header_length > data.size() - header_start) return cloud_error(path, "truncated .npy header");
  const std::string_view header = data.substr(header_start, header_length);
  // The header is a Python dict literal: {'descr': '<f4', 'fortran_order': False, 'shape': (N, 3), }
  const auto value_of = [&](std::string_view key) -> std::string_view {
    std::string quoted(1, '\'');  // built in steps: g++ 12 warns falsely on "'" + key + "'"
    quoted.append(key).push_back('\'');
    const size_t at = header.find(quoted);
    if (at == std::string_view::npos) return {};
    size_t colon = header.find(':', at);
    if (colon == std::string_view::npos) return {};
    size_t begin = colon + 1;
    while (begin < header.size() && header[begin] == ' ') ++begin;
    size_t end = begin;
    if (begin < header.size() && header[begin] == '(') end = header.find(')', begin);
    else if (begin < header.size() && header[begin] == '\'') end = header.find('\'', begin + 1);
    else
      while (end < header.size() && header[end] != ',' && header[end] != '}') ++end;
    if (end == std::string_view::npos) return {};
    return header.substr(begin, end + (header[begin] == '(' || header[begin] == '\'' ? 1 : 0) - begin);
  };
  const std::string_view descr = value_of("descr"), order = value_of("fortran_order"), shape = value_of("shape");
  if (descr.empty() || order.empty() || shape.empty()) return cloud_error(path, "malformed .npy header");
  size_t item = 0;
  if (descr == "'<f4'") item = 4;
  else if (descr == "'<f8'") item = 8;
  else return cloud_error(path, ".npy dtype " + printable(descr) + " (float32 or float64, little-endian, are read)");
  const bool fortran = order == "True";
  if (!fortran && order != "False") return cloud_error(path, "malformed .npy header (fortran_order)");
  // shape: "(N, C)" with optional spaces and a trailing comma.
  std::vector<int64_t> dims;
  for (size_t i = 1; i + 1 < shape.size();) {
    while (i + 1 < shape.size() && (shape[i] == ' ' || shape[i] == ',')) ++i;
    size_t j = i;
    while (j + 1 < shape.size() && shape[j] >= '0' && shape[j] <= '9') ++j;
    if (j == i) {
      if (i + 1 < shape.size()) return cloud_error(path, "malformed .npy shape " + printable(shape));
      break;
    }
    int64_t d;
    if (!mesh_io::parse_int64(shape.substr(i, j - i), d)) return cloud_error(path, "malformed .npy shape " + printable(shape));
    dims.push_back(d);
    i = j;
  }
  if (dims.size() != 2 || (dims[1] != 3 && dims[1] != 6))
    return cloud_error(path, ".npy shape " + printable(shape) + " (N x 3 or N x 6 is read)");
  const uint64_t n = static_cast<uint64_t>(dims[0]), columns = static_cast<uint64_t>(dims[1]);
  const size_t data_start = header_start + header_length;
  const uint64_t available = data.size() - data_start;
  if (n > available / (columns * item) || n * columns * item != available)
    return cloud_error(path, ".npy shape " + printable(shape) + " needs " +
                                 (n > available / (columns * item) ? std::string("more") : std::to_string(n * columns * item)) +
                                 " bytes of data, the file has " + std::to_string(available));
  if (n > options.max_elements) return cloud_error(path, "too many points");
  const char* base = data.data() + data_start;
  const auto value = [&](uint64_t row, uint64_t col) {
    const uint64_t index = fortran ? col * n + row : row * columns + col;
    if (item == 4) {
      float f;
      std::memcpy(&f, base + index * 4, 4);
      return static_cast<double>(f);
    }
    double d;
    std::memcpy(&d, base + index * 8, 8);
    return d;
  };
  cloud.points.resize(n);
  if (columns == 6) cloud.normals.resize(n);
  for (uint64_t i = 0; i < n; ++i) {
    cloud.points[i] = Vec3(value(i, 0), value(i, 1), value(i, 2));
    if (columns == 6) cloud.normals[i] = Vec3(value(i, 3), value(i, 4), value(i, 5));
  }
  return {};
}

Status finish_cloud(const std::string& path, PointCloud& cloud) {
  if (cloud.points.empty()) return cloud_error(path, "no points");
  for (size_t i = 0; i < cloud.points.size(); ++i)
    if (!cloud.points[i].allFinite())
      return cloud_error(path, "point " + std::to_string(i) + " has a NaN or infinite coordinate");
  for (size_t i = 0; i < cloud.normals.size(); ++i) {
    Vec3& normal = cloud.normals[i];
    if (!normal.allFinite()) return cloud_error(path, "normal " + std::to_string(i) + " has a NaN or infinite value");
    // Scaled by its largest component first: a subnormal or huge normal still comes out of unit length.
    const double largest = normal.cwiseAbs().maxCoeff();
    if (largest == 0) return cloud_error(path, "normal " + std::to_string(i) + " has zero length");
    normal /= largest;
    normal.normalize();
  }
  if (!cloud.colors.empty() && cloud.colors.size() != cloud.points.size()) cloud.colors.clear();
  return {};
}

}  // namespace

bool is_point_cloud_format(MeshFormat format) {
  for (const MeshFormatInfo& f : mesh_formats())
    if (f.format == format) return f.points_only;
  return false;
}

Result<bool> is_point_cloud_file(const std::string& path) {
  MM_ASSIGN_OR_RETURN(const MeshFormat format, mesh_format_from_path(path));
  if (is_point_cloud_format(format)) return true;
  if (format != MeshFormat::ply) return false;
  // The header alone tells: a face element with a non-zero count makes it a mesh. Its first
  // 64 KiB hold it in practice, so the file (read again by the reader) is not read whole here.
  std::string data(64 << 10, '\0');
  if (std::FILE* file = std::fopen(path.c_str(), "rb")) {
    data.resize(std::fread(data.data(), 1, data.size(), file));
    std::fclose(file);
  } else {
    data.clear();
  }
  if (data.find("end_header") == std::string::npos) {
    MM_ASSIGN_OR_RETURN(data, mesh_io::read_file(path));  // a longer header, or the reader's error
  }
  const size_t end = data.find("end_header");
  const std::string_view header(data.data(), end == std::string::npos ? data.size() : end);
  size_t at = 0;
  while ((at = header.find("element face ", at)) != std::string_view::npos) {
    at += 13;
    if (at < header.size() && header[at] != '0') return false;
  }
  return true;
}

Result<PointCloud> read_point_cloud(const std::string& path, const ReadOptions& options) {
  MM_ASSIGN_OR_RETURN(const MeshFormat format, mesh_format_from_path(path));
  MM_ASSIGN_OR_RETURN(const std::string data, mesh_io::read_file(path));
  return read_point_cloud_data(data, format, path, options);
}

Result<PointCloud> read_point_cloud_data(std::string_view data, MeshFormat format, const std::string& path,
                                         const ReadOptions& options) {
  if (data.empty()) return cloud_error(path, "empty file");
  PointCloud cloud;
  Status status;
  try {
    switch (format) {
      case MeshFormat::xyz: status = read_text_cloud(path, data, false, cloud, options); break;
      case MeshFormat::pts: status = read_text_cloud(path, data, true, cloud, options); break;
      case MeshFormat::npy: status = read_npy(path, data, cloud, options); break;
      case MeshFormat::ply: {
        Mesh mesh;
        status = mesh_io::read_ply(path, data, mesh, options, &cloud.normals);
        if (status.ok() && !mesh.faces.empty()) return cloud_error(path, "has faces: a mesh, not a point cloud");
        cloud.points = std::move(mesh.vertices);
        cloud.colors = std::move(mesh.vertex_colors);
        break;
      }
      default: return cloud_error(path, "not a point cloud format (expected .ply .xyz .pts or .npy)");
    }
  } catch (const std::bad_alloc&) {
    return cloud_error(path, "out of memory while reading (file too large?)");
  }
  MM_RETURN_IF_ERROR(status);
  MM_RETURN_IF_ERROR(finish_cloud(path, cloud));
  return cloud;
}

void estimate_normals(PointCloud& cloud, int k) {
  const size_t n = cloud.points.size();
  cloud.normals.assign(n, Vec3(0, 0, 1));
  if (n < 3) return;
  const size_t neighbours = std::min<size_t>(static_cast<size_t>(std::max(k, 3)), n);
  const PointList list{cloud.points};
  PointKdTree tree(3, list, nanoflann::KDTreeSingleIndexAdaptorParams(16));
  tree.buildIndex();
  std::vector<uint32_t> knn(n * neighbours);  // (n_points, neighbours), nearest first, itself included

#pragma omp parallel for schedule(dynamic, 256)
  for (size_t i = 0; i < n; ++i) {
    std::vector<double> d2(neighbours);
    tree.knnSearch(cloud.points[i].data(), neighbours, &knn[i * neighbours], d2.data());
    Vec3 mean = Vec3::Zero();
    for (size_t j = 0; j < neighbours; ++j) mean += cloud.points[knn[i * neighbours + j]];
    mean /= static_cast<double>(neighbours);
    Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
    for (size_t j = 0; j < neighbours; ++j) {
      const Vec3 d = cloud.points[knn[i * neighbours + j]] - mean;
      covariance += d * d.transpose();
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver(covariance);
    const Vec3 normal = solver.eigenvectors().col(0);  // eigenvalues ascending
    if (normal.allFinite() && normal.norm() > 0) cloud.normals[i] = normal.normalized();
  }

  // Orientation: Prim's minimum spanning tree over the (symmetrised) neighbour graph with weight
  // 1 - |n_i . n_j|, each part started at its point farthest from the part's centre.
  std::vector<std::vector<uint32_t>> adjacent(n);
  for (size_t i = 0; i < n; ++i)
    for (size_t j = 1; j < neighbours; ++j) {
      const uint32_t o = knn[i * neighbours + j];
      adjacent[i].push_back(o);
      adjacent[o].push_back(static_cast<uint32_t>(i));
    }
  for (auto& list : adjacent) {
    std::sort(list.begin(), list.end());
    list.erase(std::unique(list.begin(), list.end()), list.end());
  }
  // Parts (connected components of the graph), each with its centre.
  std::vector<int32_t> part(n, -1);
  std::vector<std::vector<uint32_t>> members;
  for (size_t s = 0; s < n; ++s) {
    if (part[s] >= 0) continue;
    const int32_t id = static_cast<int32_t>(members.size());
    members.emplace_back();
    std::vector<uint32_t> stack{static_cast<uint32_t>(s)};
    part[s] = id;
    while (!stack.empty()) {
      const uint32_t v = stack.back();
      stack.pop_back();
      members[id].push_back(v);
      for (uint32_t o : adjacent[v])
        if (part[o] < 0) {
          part[o] = id;
          stack.push_back(o);
        }
    }
  }
  std::vector<char> done(n, 0);
  for (const std::vector<uint32_t>& m : members) {
    Vec3 centre = Vec3::Zero();
    for (uint32_t v : m) centre += cloud.points[v];
    centre /= static_cast<double>(m.size());
    uint32_t seed = m[0];
    for (uint32_t v : m)
      if ((cloud.points[v] - centre).squaredNorm() > (cloud.points[seed] - centre).squaredNorm() ||
          ((cloud.points[v] - centre).squaredNorm() == (cloud.points[seed] - centre).squaredNorm() && v < seed))
        seed = v;
    if (cloud.normals[seed].dot(cloud.points[seed] - centre) < 0) cloud.normals[seed] = -cloud.normals[seed];
    using Edge = std::tuple<double, uint32_t, uint32_t>;  // weight, to, from; ties by index
    std::priority_queue<Edge, std::vector<Edge>, std::greater<Edge>> frontier;
    const auto push_edges = [&](uint32_t v) {
      done[v] = 1;
      for (uint32_t o : adjacent[v])
        if (!done[o]) frontier.emplace(1.0 - std::abs(cloud.normals[v].dot(cloud.normals[o])), o, v);
    };
    push_edges(seed);
    while (!frontier.empty()) {
      const auto [weight, to, from] = frontier.top();
      frontier.pop();
      if (done[to]) continue;
      if (cloud.normals[to].dot(cloud.normals[from]) < 0) cloud.normals[to] = -cloud.normals[to];
      push_edges(to);
    }
  }
}

Mesh surface_elements(const PointCloud& cloud, int k) {
  Mesh mesh;
  const size_t n = cloud.points.size();
  if (n == 0 || cloud.normals.size() != n) return mesh;
  const size_t neighbours = std::min<size_t>(static_cast<size_t>(std::max(k, 1)) + 1, n);
  const PointList list{cloud.points};
  PointKdTree tree(3, list, nanoflann::KDTreeSingleIndexAdaptorParams(16));
  tree.buildIndex();
  BoundingBox box;
  box.min = box.max = cloud.points[0];
  for (const Vec3& p : cloud.points) {
    box.min = box.min.cwiseMin(p);
    box.max = box.max.cwiseMax(p);
  }
  const double smallest = 1e-6 * std::max(box.diagonal(), 1e-300);  // duplicate points keep an area
  mesh.vertices.resize(3 * n);
  mesh.faces.resize(n);
  const double pi = std::acos(-1.0);
#pragma omp parallel for schedule(dynamic, 256)
  for (size_t i = 0; i < n; ++i) {
    std::vector<uint32_t> ids(neighbours);
    std::vector<double> d2(neighbours);
    const size_t found = tree.knnSearch(cloud.points[i].data(), neighbours, ids.data(), d2.data());
    const double r = std::max(std::sqrt(d2[found - 1]), smallest);
    const double area = pi * r * r / static_cast<double>(std::max<size_t>(found - 1, 1));
    const double radius = std::sqrt(4.0 * area / (3.0 * std::sqrt(3.0)));  // circumradius for that area
    const Vec3& normal = cloud.normals[i];
    const Vec3 u = normal.unitOrthogonal(), v = normal.cross(u);
    for (int c = 0; c < 3; ++c) {
      const double angle = pi / 2 + c * 2 * pi / 3;
      mesh.vertices[3 * i + c] = cloud.points[i] + radius * (std::cos(angle) * u + std::sin(angle) * v);
    }
    const int32_t base = static_cast<int32_t>(3 * i);
    mesh.faces[i] = {base, base + 1, base + 2};
  }
  return mesh;
}

}  // namespace mm
