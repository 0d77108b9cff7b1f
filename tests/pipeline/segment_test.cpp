#include "meshmosaic/pipeline/segment.h"

#include <gtest/gtest.h>

#include <map>
#include <set>

#include "../mesh/test_util.h"
#include "meshmosaic/mesh/geometry.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/mesh/preprocess.h"
#include "meshmosaic/pipeline/boundary.h"
#include "meshmosaic/pipeline/face_graph.h"
#include "meshmosaic/pipeline/order.h"

namespace mm {
namespace {

const char* kMeshes[] = {"spot.obj", "spot_quads.obj", "bunny.obj", "teapot.obj", "suzanne.obj", "boat.obj"};

Mesh load_clean(const std::string& name) {
  auto mesh = read_mesh(testing_util::data_path(name));
  EXPECT_TRUE(mesh.ok());
  Mesh m = *mesh;
  clean_mesh(m);
  return m;
}

// Number of edge-connected pieces of each label.
std::map<int32_t, int> pieces_per_label(const Mesh& mesh, const std::vector<int32_t>& labels) {
  std::vector<int32_t> pieces = labels;
  split_disconnected_labels(mesh, pieces);
  std::map<int32_t, std::set<int32_t>> by_label;
  for (size_t f = 0; f < labels.size(); ++f) by_label[labels[f]].insert(pieces[f]);
  std::map<int32_t, int> count;
  for (const auto& [l, s] : by_label) count[l] = static_cast<int>(s.size());
  return count;
}

struct ModeCase {
  const char* mode;
  int patch_faces;
};

TEST(Segmentation, InvariantsOnEveryTestMesh) {
  const ModeCase modes[] = {{"auto", 300}, {"auto", 2000}, {"random", 400}, {"components", 2000}, {"none", 2000}};
  for (const char* name : kMeshes) {
    const Mesh mesh = load_clean(name);
    int32_t n_components = 0;
    const std::vector<int32_t> component = connected_components(mesh, Connectivity::edge, &n_components);
    for (const ModeCase& mc : modes) {
      auto options = parse_segment_mode(mc.mode);
      ASSERT_TRUE(options.ok());
      options->patch_faces = mc.patch_faces;
      options->seed = 5;
      auto seg = segment_mesh(mesh, *options);
      ASSERT_TRUE(seg.ok()) << seg.status().message();
      const std::string what = std::string(name) + " " + mc.mode + " " + std::to_string(mc.patch_faces);
      ASSERT_EQ(seg->labels.size(), mesh.n_faces()) << what;
      std::vector<int> size(seg->n_patches, 0);
      for (int32_t l : seg->labels) {
        ASSERT_GE(l, 0) << what;
        ASSERT_LT(l, seg->n_patches) << what;
        ++size[l];
      }
      for (int s : size) EXPECT_GT(s, 0) << what;  // labels are compact
      // Patches are edge-connected, except that components too small to stand alone join the
      // nearest patch (auto, components): then a patch's extra pieces are whole small components.
      const auto pieces = pieces_per_label(mesh, seg->labels);
      for (const auto& [l, n] : pieces) {
        if (n == 1) continue;
        // `none` is one patch by definition (exactly DeepMesh), connected or not.
        EXPECT_TRUE(std::string(mc.mode) == "auto" || std::string(mc.mode) == "components" ||
                    std::string(mc.mode) == "none")
            << what;
      }
      if (std::string(mc.mode) == "auto") {
        // Size bound: no patch exceeds --patch-faces unless a tiny component was merged into it.
        for (int32_t l = 0; l < seg->n_patches; ++l)
          if (pieces.at(l) == 1) {
            EXPECT_LE(size[l], mc.patch_faces) << what << " patch " << l;
          }
      }
      if (std::string(mc.mode) == "none") {
        EXPECT_EQ(seg->n_patches, 1) << what;
      }
      if (std::string(mc.mode) == "components") {
        EXPECT_LE(seg->n_patches, n_components) << what;
      }
    }
  }
}

TEST(Segmentation, AutoFollowsCreasesOnACube) {
  // A subdivided cube: 6 faces of 8x8 quads. With a bound above one side, auto keeps each side
  // whole: every patch is planar (one normal), because crossing an edge of the cube is expensive.
  Mesh cube;
  const int n = 8;
  for (int side = 0; side < 6; ++side) {
    const int axis = side / 2;
    const double s = side % 2 ? 1.0 : -1.0;
    const int32_t base = static_cast<int32_t>(cube.vertices.size());
    for (int i = 0; i <= n; ++i)
      for (int j = 0; j <= n; ++j) {
        Vec3 p;
        p[axis] = s;
        p[(axis + 1) % 3] = -1.0 + 2.0 * i / n;
        p[(axis + 2) % 3] = -1.0 + 2.0 * j / n;
        cube.vertices.push_back(p);
      }
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) {
        const int32_t a = base + i * (n + 1) + j, b = a + 1, c = a + n + 1, d = c + 1;
        if (s > 0) {
          cube.faces.push_back({a, c, d});
          cube.faces.push_back({a, d, b});
        } else {
          cube.faces.push_back({a, d, c});
          cube.faces.push_back({a, b, d});
        }
      }
  }
  auto welded_path = testing_util::TempDir();
  ASSERT_TRUE(write_mesh(welded_path.file("cube.obj"), cube).ok());
  auto welded = read_mesh(welded_path.file("cube.obj"));  // welds the shared cube edges
  ASSERT_TRUE(welded.ok());
  SegmentOptions options;
  options.patch_faces = 2 * n * n + 10;  // one side fits, two do not
  auto seg = segment_mesh(*welded, options);
  ASSERT_TRUE(seg.ok());
  const FaceGraph g = build_face_graph(*welded);
  std::vector<std::set<std::array<long, 3>>> normals(seg->n_patches);
  for (size_t f = 0; f < welded->n_faces(); ++f) {
    const Vec3& nf = g.normals[f];
    normals[seg->labels[f]].insert({std::lround(nf[0]), std::lround(nf[1]), std::lround(nf[2])});
  }
  EXPECT_EQ(seg->n_patches, 6);
  for (const auto& s : normals) EXPECT_EQ(s.size(), 1u);
}

TEST(Segmentation, LabelsFileIsValidated) {
  testing_util::TempDir dir;
  const Mesh mesh = load_clean("boat.obj");
  std::string good;
  for (size_t f = 0; f < mesh.n_faces(); ++f) good += std::to_string(f < 70 ? 3 : 9) + "\n";
  testing_util::write_bytes(dir.file("good.txt"), good);
  auto labels = read_face_labels(dir.file("good.txt"), mesh.n_faces());
  ASSERT_TRUE(labels.ok());
  EXPECT_EQ((*labels)[0], 3);
  testing_util::write_bytes(dir.file("short.txt"), "1\n2\n");
  testing_util::write_bytes(dir.file("word.txt"), "1\nx\n");
  testing_util::write_bytes(dir.file("negative.txt"), "1\n-2\n");
  for (const char* bad : {"short.txt", "word.txt", "negative.txt", "missing.txt"}) {
    auto r = read_face_labels(dir.file(bad), mesh.n_faces());
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_EQ(r.status().code(), ErrorCode::bad_input);
    EXPECT_NE(r.status().message().find(dir.file(bad)), std::string::npos);
  }
  EXPECT_FALSE(parse_segment_mode("kmeans").ok());
  EXPECT_FALSE(parse_segment_mode("labels:").ok());
}

TEST(PatchOrder, EveryPatchAfterAComponentsFirstTouchesAnEarlierOne) {
  for (const char* name : kMeshes) {
    const Mesh mesh = load_clean(name);
    SegmentOptions options;
    options.patch_faces = 250;
    auto seg = segment_mesh(mesh, options);
    ASSERT_TRUE(seg.ok());
    const auto patches = describe_patches(mesh, seg->labels, seg->n_patches);
    for (int up = 0; up < 3; ++up) {
      const auto order = bfs_patch_order(patches, up);
      ASSERT_EQ(order.size(), patches.size());
      EXPECT_EQ(std::set<int32_t>(order.begin(), order.end()).size(), patches.size());
      std::vector<char> done(patches.size(), 0);
      for (size_t i = 0; i < order.size(); ++i) {
        const int32_t p = order[i];
        bool touches = false;
        for (int32_t q : patches[p].neighbours) touches |= done[q] != 0;
        if (!touches) {
          // A restart: the lowest of all patches not yet visited, with no visited neighbour.
          for (size_t j = i + 1; j < order.size(); ++j)
            EXPECT_LE(patches[p].centroid[up], patches[order[j]].centroid[up] + 1e-12) << name;
          for (int32_t q : patches[p].neighbours) EXPECT_FALSE(done[q]);
        }
        done[p] = 1;
      }
    }
  }
}

TEST(PatchOrder, PatchesMeetingAtACornerTouchButAreNotNeighbours) {
  // A 2 x 2 grid of squares, one patch each: diagonal squares share only the centre vertex.
  Mesh mesh;
  for (int j = 0; j < 3; ++j)
    for (int i = 0; i < 3; ++i) mesh.vertices.emplace_back(i, j, 0);
  std::vector<int32_t> labels;
  for (int j = 0; j < 2; ++j)
    for (int i = 0; i < 2; ++i) {
      const int32_t a = i + 3 * j;
      mesh.faces.push_back({a, a + 1, a + 4});
      mesh.faces.push_back({a, a + 4, a + 3});
      labels.insert(labels.end(), 2, i + 2 * j);
    }
  const auto patches = describe_patches(mesh, labels, 4);
  EXPECT_EQ(patches[0].neighbours, (std::vector<int32_t>{1, 2}));
  EXPECT_EQ(patches[0].touching, (std::vector<int32_t>{1, 2, 3}));
  EXPECT_EQ(patches[1].neighbours, (std::vector<int32_t>{0, 3}));
  EXPECT_EQ(patches[1].touching, (std::vector<int32_t>{0, 2, 3}));
}

TEST(Boundary, NearestFirstWithinMarginAndCapped) {
  const Mesh mesh = load_clean("bunny.obj");
  SegmentOptions options;
  options.patch_faces = 600;
  auto seg = segment_mesh(mesh, options);
  ASSERT_TRUE(seg.ok());
  ASSERT_GE(seg->n_patches, 3);
  // "Generated" = every face outside patch 0.
  std::vector<int32_t> target, others;
  for (size_t f = 0; f < mesh.n_faces(); ++f) {
    (seg->labels[f] == 0 ? target : others).push_back(static_cast<int32_t>(f));
  }
  Mesh generated;
  generated.vertices = mesh.vertices;
  for (int32_t f : others) generated.faces.push_back(mesh.faces[f]);
  const double margin = 0.02 * bounding_box(mesh).diagonal();
  // Brute-force distance from a generated face's centroid to the patch surface.
  const auto distance = [&](int32_t g) {
    const Face& t = generated.faces[g];
    const Vec3 c = (generated.vertices[t[0]] + generated.vertices[t[1]] + generated.vertices[t[2]]) / 3.0;
    double best = 1e300;
    for (const Vec3& q : {c, generated.vertices[t[0]], generated.vertices[t[1]], generated.vertices[t[2]]})
      for (int32_t f : target) {
        const Face& p = mesh.faces[f];
        best = std::min(best, (closest_point_on_triangle(q, mesh.vertices[p[0]], mesh.vertices[p[1]], mesh.vertices[p[2]]) - q).norm());
      }
    return best;
  };
  std::vector<double> all(generated.n_faces());
  size_t within = 0;
  for (size_t g = 0; g < all.size(); ++g) within += (all[g] = distance(static_cast<int32_t>(g))) <= margin;
  for (int cap : {16, 512}) {
    const auto boundary = select_boundary_faces(generated, mesh, target, {cap, margin});
    EXPECT_EQ(boundary.size(), std::min<size_t>(cap, within));
    std::set<int32_t> chosen(boundary.begin(), boundary.end());
    EXPECT_EQ(chosen.size(), boundary.size());
    for (size_t i = 0; i < boundary.size(); ++i) {
      EXPECT_NEAR(all[boundary[i]], distance(boundary[i]), 0);
      EXPECT_LE(all[boundary[i]], margin);
      if (i > 0) {
        EXPECT_LE(all[boundary[i - 1]], all[boundary[i]]);  // nearest first
      }
    }
    // Nothing left out is nearer than the farthest chosen face.
    for (size_t g = 0; g < all.size(); ++g)
      if (!chosen.count(static_cast<int32_t>(g)) && !boundary.empty()) {
        EXPECT_GE(all[g], all[boundary.back()]);
      }
  }
  EXPECT_TRUE(select_boundary_faces(Mesh{}, mesh, target, {512, margin}).empty());
}

}  // namespace
}  // namespace mm
