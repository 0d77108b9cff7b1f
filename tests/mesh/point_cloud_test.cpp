#include "meshmosaic/mesh/point_cloud.h"

#include <gtest/gtest.h>
#include <omp.h>

#include <cmath>
#include <cstring>

#include "meshmosaic/core/random.h"
#include "test_util.h"

namespace mm {
namespace {

using testing_util::TempDir;
using testing_util::write_bytes;

// A .npy file of header dict `header` (padded as numpy pads it) and data bytes `payload`.
std::string npy_with_header(std::string header, const std::string& payload, int version = 1) {
  const size_t prefix = version == 1 ? 10 : 12;
  while ((prefix + header.size() + 1) % 64 != 0) header += ' ';
  header += '\n';
  std::string out = "\x93NUMPY";
  out += static_cast<char>(version);
  out += '\0';
  if (version == 1) {
    const uint16_t n = static_cast<uint16_t>(header.size());
    out.append(reinterpret_cast<const char*>(&n), 2);
  } else {
    const uint32_t n = static_cast<uint32_t>(header.size());
    out.append(reinterpret_cast<const char*>(&n), 4);
  }
  return out + header + payload;
}

// A .npy file: `descr` as numpy writes it, `shape` as "(N, C)", `payload` the data bytes.
std::string npy(const std::string& descr, const std::string& shape, const std::string& payload, bool fortran = false,
                int version = 1) {
  return npy_with_header("{'descr': '" + descr + "', 'fortran_order': " + (fortran ? "True" : "False") +
                             ", 'shape': " + shape + ", }",
                         payload, version);
}

template <class T>
std::string bytes_of(const std::vector<T>& values) {
  return std::string(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(T));
}

TEST(PointCloud, EveryFormatReadsItsPointsAndNormals) {
  TempDir dir;
  write_bytes(dir.file("a.xyz"), "# a comment\n0 0 0\n1 0 0\n\n0 1 0\n");
  write_bytes(dir.file("b.xyz"), "0 0 0 0 0 2\n1 0 0 0 0 -1\n");
  write_bytes(dir.file("c.pts"), "2\n0 0 0\n1 2 3\n");
  write_bytes(dir.file("d.npy"), npy("<f4", "(2, 3)", bytes_of(std::vector<float>{0, 0, 0, 1, 2, 3})));
  write_bytes(dir.file("e.npy"), npy("<f8", "(2, 6)", bytes_of(std::vector<double>{0, 0, 0, 3, 0, 0, 1, 2, 3, 0, 1, 0}), false, 2));
  // Fortran order: columns one after the other.
  write_bytes(dir.file("f.npy"), npy("<f4", "(2, 3)", bytes_of(std::vector<float>{0, 1, 0, 2, 0, 3}), true));
  write_bytes(dir.file("g.ply"), "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
                                 "property float z\nproperty float nx\nproperty float ny\nproperty float nz\n"
                                 "property uchar red\nproperty uchar green\nproperty uchar blue\n"
                                 "end_header\n0 0 0 0 0 1 255 0 0\n1 2 3 1 0 0 0 255 0\n");
  struct Expect {
    const char* file;
    size_t points;
    bool normals;
  };
  for (const Expect& e : {Expect{"a.xyz", 3, false}, Expect{"b.xyz", 2, true}, Expect{"c.pts", 2, false},
                          Expect{"d.npy", 2, false}, Expect{"e.npy", 2, true}, Expect{"f.npy", 2, false},
                          Expect{"g.ply", 2, true}}) {
    auto is_cloud = is_point_cloud_file(dir.file(e.file));
    ASSERT_TRUE(is_cloud.ok()) << e.file;
    EXPECT_TRUE(*is_cloud) << e.file;
    auto cloud = read_point_cloud(dir.file(e.file));
    ASSERT_TRUE(cloud.ok()) << e.file << ": " << cloud.status().message();
    EXPECT_EQ(cloud->points.size(), e.points) << e.file;
    EXPECT_EQ(cloud->normals.size(), e.normals ? e.points : 0u) << e.file;
    for (const Vec3& n : cloud->normals) EXPECT_NEAR(n.norm(), 1.0, 1e-12) << e.file;
    if (e.points == 2 && std::string(e.file) != "b.xyz") {
      EXPECT_EQ(cloud->points[1], Vec3(1, 2, 3)) << e.file;
    }
  }
  auto ply = read_point_cloud(dir.file("g.ply"));
  EXPECT_EQ(ply->colors, (std::vector<Rgb>{{255, 0, 0}, {0, 255, 0}}));
  EXPECT_EQ(ply->normals[1], Vec3(1, 0, 0));
  auto e = read_point_cloud(dir.file("e.npy"));
  EXPECT_EQ(e->normals[0], Vec3(1, 0, 0));
  // A PLY with faces is a mesh.
  auto mesh_ply = is_point_cloud_file(testing_util::data_path("../data/boat.obj"));
  ASSERT_TRUE(mesh_ply.ok());
  EXPECT_FALSE(*mesh_ply);
}

// Normals given at any finite scale come out of unit length, subnormal and near-overflow ones too
// (their plain norm loses precision or overflows to infinity).
TEST(PointCloud, NormalsOfAnyScaleBecomeUnit) {
  const std::vector<double> rows{0, 0, 0, 3e-310, 4e-310, 0,  //
                                 1, 0, 0, 1e308, -1e308, 1e308,  //
                                 0, 1, 0, 0, 0, 5e-324};
  auto cloud = read_point_cloud_data(npy("<f8", "(3, 6)", bytes_of(rows)), MeshFormat::npy, "n.npy");
  ASSERT_TRUE(cloud.ok()) << cloud.status().message();
  ASSERT_EQ(cloud->normals.size(), 3u);
  for (const Vec3& n : cloud->normals) EXPECT_NEAR(n.norm(), 1.0, 1e-12);
  EXPECT_NEAR(cloud->normals[0].x(), 0.6, 1e-12);
  EXPECT_NEAR(cloud->normals[1].y(), -1 / std::sqrt(3.0), 1e-12);
  EXPECT_EQ(cloud->normals[2], Vec3(0, 0, 1));
}

TEST(PointCloud, BadFilesFailWithOneLine) {
  TempDir dir;
  const std::string three = bytes_of(std::vector<float>{0, 0, 0, 1, 0, 0, 0, 1, 0});
  const float nan = std::nanf("");
  struct Case {
    const char* file;
    std::string bytes;
    const char* expected;
  };
  const Case cases[] = {
      {"m.npy", "\x93NUMPX" + std::string(10, '\0'), "wrong magic"},
      {"v.npy", npy("<f4", "(3, 3)", three, false, 7), "version 7"},
      {"i.npy", npy("<i4", "(3, 3)", three), "dtype"},
      {"b.npy", npy(">f4", "(3, 3)", three), "dtype"},
      {"s.npy", npy("<f4", "(3, 4)", three), "N x 3 or N x 6"},
      {"o.npy", npy("<f4", "(9,)", three), "N x 3 or N x 6"},
      {"t.npy", npy("<f4", "(4, 3)", three), "bytes of data"},
      {"h.npy", npy("<f4", "(100000000000000, 3)", three), "bytes of data"},
      {"n.npy", npy("<f4", "(3, 3)", bytes_of(std::vector<float>{0, 0, 0, nan, 0, 0, 0, 1, 0})), "NaN"},
      {"ns.npy", npy_with_header("{'descr': '<f4', 'fortran_order': False, }", three), "malformed .npy header"},
      {"nd.npy", npy_with_header("{'fortran_order': False, 'shape': (3, 3), }", three), "malformed .npy header"},
      // The header's length field runs past the end of the file (version 1), or is cut itself (version 2).
      {"th.npy", npy("<f4", "(3, 3)", three).substr(0, 40), "truncated .npy header"},
      {"t2.npy", npy("<f4", "(3, 3)", three, false, 2).substr(0, 11), "truncated .npy header"},
      {"c.xyz", "0 0 0\n1 0 0 5\n", "expected 3 or 6 numbers"},
      {"x.xyz", "0 0 0 0 0 1\n1 0 0\n", "numbers where the first point had 6"},
      {"q.xyz", "0 0 0\n1 nan 0\n", "NaN"},
      {"z.xyz", "0 0 0 0 0 0\n", "zero length"},
      {"e.xyz", "# nothing\n", "no points"},
      {"p.pts", "3\n0 0 0\n1 0 0\n", "declares 3 points but holds 2"},
      {"l.pts", "99999999999\n0 0 0\n", "more than the file holds"},
      {"n.pts", "2\n0 0 0\n1 nan 0\n", "line 3: NaN or infinite value 'nan'"},
      {"na.ply", "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\n"
                 "end_header\n0 0 0\n1 nan 0\n",
       "NaN or infinite"},
      {"nb.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                 "property float z\nend_header\n" + bytes_of(std::vector<float>{0, 0, 0, 1, 0, 0, 0, nan, 0}),
       "NaN or infinite"},
      {"f.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
       "has faces"},
  };
  for (const Case& c : cases) {
    const std::string path = dir.file(c.file);
    write_bytes(path, c.bytes);
    auto cloud = read_point_cloud(path);
    ASSERT_FALSE(cloud.ok()) << c.file;
    EXPECT_EQ(cloud.status().code(), ErrorCode::bad_input) << c.file;
    EXPECT_EQ(cloud.status().message().rfind(path + ": ", 0), 0u) << cloud.status().message();
    EXPECT_NE(cloud.status().message().find(c.expected), std::string::npos) << c.file << ": " << cloud.status().message();
    EXPECT_EQ(cloud.status().message().find('\n'), std::string::npos) << c.file;
  }
  // Point cloud formats are not meshes, and are never written.
  write_bytes(dir.file("a.xyz"), "0 0 0\n");
  EXPECT_FALSE(read_mesh(dir.file("a.xyz")).ok());
  EXPECT_FALSE(check_output_path(dir.file("out.xyz")).ok());
}

// Points on two spheres apart: every estimated normal points away from its own sphere's centre,
// the same at any thread count.
TEST(PointCloud, EstimatedNormalsPointOutwards) {
  PointCloud cloud;
  Rng rng(5);
  const Vec3 centres[2] = {Vec3(0, 0, 0), Vec3(5, 1, 0)};
  for (int s = 0; s < 2; ++s)
    for (int i = 0; i < 3000; ++i) {
      Vec3 d(rng.uniform() * 2 - 1, rng.uniform() * 2 - 1, rng.uniform() * 2 - 1);
      if (d.norm() < 1e-3 || d.norm() > 1) {
        --i;
        continue;
      }
      cloud.points.push_back(centres[s] + (s == 0 ? 1.0 : 0.5) * d.normalized());
    }
  PointCloud other = cloud;
  omp_set_num_threads(1);
  estimate_normals(cloud);
  omp_set_num_threads(3);
  estimate_normals(other);
  EXPECT_EQ(cloud.normals, other.normals);
  size_t good = 0;
  for (size_t i = 0; i < cloud.points.size(); ++i) {
    const Vec3 radial = (cloud.points[i] - centres[i < 3000 ? 0 : 1]).normalized();
    good += cloud.normals[i].dot(radial) > 0.9;
  }
  EXPECT_GE(good, cloud.points.size() * 99 / 100);
}

}  // namespace
}  // namespace mm
