#include "meshmosaic/pipeline/segment.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <numeric>
#include <set>

#include "../mesh/shapes.h"
#include "../mesh/test_util.h"
#include "meshmosaic/core/random.h"
#include "meshmosaic/mesh/geometry.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/mesh/point_cloud.h"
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

// A closed box on the grid lines[0] × lines[1] × lines[2], faces winding outward, corners shared.
// With coordinates that are multiples of 3 every centroid is a whole number and the face graph is
// computed exactly, so the graph of the box's mirror image is exactly the mirrored graph.
Mesh grid_box(const std::array<std::vector<double>, 3>& lines) {
  Mesh box;
  std::map<std::array<double, 3>, int32_t> index;
  const auto vertex = [&](const Vec3& p) {
    auto [it, inserted] = index.try_emplace({p[0], p[1], p[2]}, static_cast<int32_t>(box.vertices.size()));
    if (inserted) box.vertices.push_back(p);
    return it->second;
  };
  for (int side = 0; side < 6; ++side) {
    const int a = side / 2, u = (a + 1) % 3, v = (a + 2) % 3;
    const bool high = side % 2 == 1;
    const auto corner = [&](size_t i, size_t j) {
      Vec3 p;
      p[a] = high ? lines[a].back() : lines[a].front();
      p[u] = lines[u][i];
      p[v] = lines[v][j];
      return vertex(p);
    };
    for (size_t i = 0; i + 1 < lines[u].size(); ++i)
      for (size_t j = 0; j + 1 < lines[v].size(); ++j) {
        // e_u × e_v = e_a: counter-clockwise seen from outside on the high side.
        const int32_t p00 = corner(i, j), p10 = corner(i + 1, j), p11 = corner(i + 1, j + 1), p01 = corner(i, j + 1);
        if (high) {
          box.faces.push_back({p00, p10, p11});
          box.faces.push_back({p00, p11, p01});
        } else {
          box.faces.push_back({p00, p11, p10});
          box.faces.push_back({p00, p01, p11});
        }
      }
  }
  return box;
}

// Lines from `start` on, `cells` cells of side 3.
std::vector<double> lines_from(double start, int cells) {
  std::vector<double> lines;
  for (int i = 0; i <= cells; ++i) lines.push_back(start + 3.0 * i);
  return lines;
}

void append(Mesh& to, const Mesh& from) {
  const int32_t base = static_cast<int32_t>(to.vertices.size());
  to.vertices.insert(to.vertices.end(), from.vertices.begin(), from.vertices.end());
  for (Face f : from.faces) to.faces.push_back({f[0] + base, f[1] + base, f[2] + base});
}

// Two boxes of 2 × 2 × 2 cells (8 faces a side) and, next to the second, one of a single cell.
Mesh three_boxes() {
  Mesh mesh;
  append(mesh, grid_box({lines_from(0, 2), lines_from(0, 2), lines_from(0, 2)}));
  append(mesh, grid_box({lines_from(30, 2), lines_from(0, 2), lines_from(0, 2)}));
  append(mesh, grid_box({lines_from(30, 1), lines_from(0, 1), lines_from(9, 1)}));
  return mesh;
}

// The mirror image of `mesh` in the plane y = z, faces still winding outward: the same shape with
// y and z swapped, so up = z on `mesh` is up = y on the mirror.
Mesh swap_y_z(Mesh mesh) {
  for (Vec3& v : mesh.vertices) std::swap(v[1], v[2]);
  for (Face& f : mesh.faces) std::swap(f[0], f[1]);
  return mesh;
}

std::vector<int32_t> labels_of(const Mesh& mesh, SegmentOptions options, int up_axis) {
  options.up_axis = up_axis;
  auto seg = segment_mesh(mesh, options);
  EXPECT_TRUE(seg.ok()) << seg.status().message();
  return seg.ok() ? seg->labels : std::vector<int32_t>{};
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

// Slivers merge into a neighbour until none is left: a patch below the minimum size has no other
// patch across any of its edges. The noisy sphere breaks into many small crease regions around
// each large one, which a large region must take in one after the other.
TEST(Segmentation, AutoLeavesNoSliverBesideAnotherPatch) {
  std::vector<std::pair<std::string, Mesh>> meshes;
  for (const char* name : kMeshes) meshes.emplace_back(name, load_clean(name));
  meshes.emplace_back("noisy sphere", test_shapes::noisy_sphere(20000));
  for (const auto& [name, mesh] : meshes)
    for (int patch_faces : {300, 2000}) {
      SegmentOptions options;
      options.patch_faces = patch_faces;
      const int min_faces = std::max(8, patch_faces / 20);
      const std::vector<int32_t> labels = labels_of(mesh, options, 1);
      ASSERT_EQ(labels.size(), mesh.n_faces());
      std::map<int32_t, int> size;
      for (int32_t l : labels) ++size[l];
      const FaceGraph g = build_face_graph(mesh);
      for (size_t f = 0; f < labels.size(); ++f)
        for (int32_t k = g.offsets[f]; k < g.offsets[f + 1]; ++k) {
          const int32_t other = labels[g.links[k].face];
          if (other != labels[f]) {
            ASSERT_GE(size[labels[f]], min_faces) << name << " " << patch_faces << ": patch " << labels[f]
                                                  << " borders patch " << other;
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
  const auto with_file = [&](const std::string& name) {
    SegmentOptions options;
    options.mode = SegmentMode::labels;
    options.labels_path = dir.file(name);
    return segment_mesh(mesh, options);
  };
  std::string good;
  for (size_t f = 0; f < mesh.n_faces(); ++f) good += std::to_string(f < 70 ? 3 : 9) + "\n";
  testing_util::write_bytes(dir.file("good.txt"), good);
  auto seg = with_file("good.txt");
  ASSERT_TRUE(seg.ok()) << seg.status().message();
  EXPECT_EQ(seg->labels[0], 0);
  EXPECT_GE(seg->n_patches, 2);
  testing_util::write_bytes(dir.file("short.txt"), good.substr(2));  // one label too few
  testing_util::write_bytes(dir.file("long.txt"), good + "3\n");     // one too many
  testing_util::write_bytes(dir.file("word.txt"), "1\nx\n");
  testing_util::write_bytes(dir.file("negative.txt"), "1\n-2\n");
  const std::string n = std::to_string(mesh.n_faces());
  const std::pair<const char*, std::string> bad[] = {
      {"short.txt", ": " + std::to_string(mesh.n_faces() - 1) + " labels for a mesh of " + n + " faces"},
      {"long.txt", ": more labels than the mesh's " + n + " faces"},
      {"word.txt", ": line 2: 'x' is not a non-negative integer label"},
      {"negative.txt", ": line 2: '-2' is not a non-negative integer label"},
      {"missing.txt", ": no such labels file"}};
  for (const auto& [name, what] : bad) {
    auto r = with_file(name);
    ASSERT_FALSE(r.ok()) << name;
    EXPECT_EQ(r.status().code(), ErrorCode::bad_input);
    EXPECT_EQ(r.status().message(), dir.file(name) + what);
  }
  EXPECT_FALSE(parse_segment_mode("kmeans").ok());
  EXPECT_FALSE(parse_segment_mode("labels:").ok());
}

TEST(Segmentation, EachModeOnThreeBoxes) {
  const Mesh mesh = three_boxes();
  ASSERT_EQ(mesh.n_faces(), 108u);
  const auto run = [&](const char* mode, int patch_faces, int min_patch_faces, uint64_t seed = 0) {
    auto options = parse_segment_mode(mode);
    EXPECT_TRUE(options.ok());
    options->patch_faces = patch_faces;
    options->min_patch_faces = min_patch_faces;
    options->seed = seed;
    auto seg = segment_mesh(mesh, *options);
    EXPECT_TRUE(seg.ok()) << mode << ": " << seg.status().message();
    return seg.ok() ? *seg : Segmentation{};
  };
  std::vector<int32_t> box(mesh.n_faces()), side(mesh.n_faces());
  for (int32_t f = 0; f < 108; ++f) {
    box[f] = f < 96 ? f / 48 : 2;
    side[f] = f < 96 ? f / 8 : 12 + (f - 96) / 2;
  }

  const Segmentation none = run("none", 8, 0);
  EXPECT_EQ(none.n_patches, 1);
  EXPECT_EQ(none.labels, std::vector<int32_t>(mesh.n_faces(), 0));

  // The single-cell box (12 faces) is below 16 faces: it joins the box it sits next to.
  const Segmentation components = run("components", 8, 16);
  EXPECT_EQ(components.n_patches, 2);
  std::vector<int32_t> expected = box;
  for (int32_t f = 96; f < 108; ++f) expected[f] = 1;
  EXPECT_EQ(components.labels, expected);
  EXPECT_EQ(run("components", 8, 1).labels, box);

  // A side is a crease region of 8 faces (2 for the small box): with a bound of 8 none is split.
  const Segmentation automatic = run("auto", 8, 1);
  EXPECT_EQ(automatic.n_patches, 18);
  EXPECT_EQ(automatic.labels, side);
  // With a bound of 6 every side of 8 faces is cut in two (⌈8 / (0.7 · 6)⌉ parts).
  const Segmentation halves = run("auto", 6, 1);
  EXPECT_EQ(halves.n_patches, 30);
  const auto pieces = pieces_per_label(mesh, halves.labels);
  std::map<int32_t, std::set<int32_t>> sides_of_patch;
  std::vector<int> size(halves.n_patches, 0);
  for (int32_t f = 0; f < 108; ++f) {
    sides_of_patch[halves.labels[f]].insert(side[f]);
    ++size[halves.labels[f]];
  }
  for (int32_t l = 0; l < halves.n_patches; ++l) {
    EXPECT_EQ(sides_of_patch[l].size(), 1u) << "patch " << l;
    EXPECT_EQ(pieces.at(l), 1) << "patch " << l;
    EXPECT_LE(size[l], 6) << "patch " << l;
  }

  // Random cells never span two boxes (patches are edge-connected); the seed draws them.
  const Segmentation random = run("random", 12, 0, 4);
  EXPECT_EQ(random.labels, run("random", 12, 0, 4).labels);
  EXPECT_GE(random.n_patches, 3);
  for (const auto& [l, n] : pieces_per_label(mesh, random.labels)) EXPECT_EQ(n, 1) << "patch " << l;
  std::set<std::vector<int32_t>> draws;
  for (uint64_t seed = 0; seed < 4; ++seed) draws.insert(run("random", 12, 0, seed).labels);
  EXPECT_GT(draws.size(), 1u);
}

TEST(Segmentation, UpAxisIsHonouredInEveryMode) {
  // An uneven box, so each up axis starts the splits somewhere else.
  const Mesh box = grid_box({{{0, 3, 9, 12, 21}, {0, 6, 9, 18, 24, 27}, {0, 3, 12, 15, 24, 30, 33}}});
  const Mesh mirror = swap_y_z(box);
  for (const char* mode : {"auto", "random", "components", "none"}) {
    for (uint64_t seed : {0, 1, 2}) {
      auto options = parse_segment_mode(mode);
      ASSERT_TRUE(options.ok());
      options->patch_faces = 40;
      options->seed = seed;
      const std::string what = std::string(mode) + " seed " + std::to_string(seed);
      const std::vector<int32_t> z_up = labels_of(box, *options, 2);
      EXPECT_EQ(z_up, labels_of(mirror, *options, 1)) << what;
      if (std::string(mode) == "auto") {
        EXPECT_NE(z_up, labels_of(box, *options, 1)) << what << ": the up axis changes nothing";
      }
    }
  }
  SegmentOptions options;
  options.up_axis = 3;
  auto bad = segment_mesh(box, options);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), ErrorCode::usage);
}

TEST(Segmentation, LabelsCountTheInputFacesDegenerateOnesIncluded) {
  testing_util::TempDir dir;
  const Mesh box = grid_box({lines_from(0, 2), lines_from(0, 2), lines_from(0, 2)});
  // Sides 0 and 1 (x low and high, not adjacent) are labelled 5, sides 2-5 are 7; degenerate
  // faces, dropped by cleaning, go in between with labels of their own.
  const auto vertex_at = [&](const Vec3& p) {
    return static_cast<int32_t>(std::find(box.vertices.begin(), box.vertices.end(), p) - box.vertices.begin());
  };
  const Face collinear = {vertex_at(Vec3(0, 0, 0)), vertex_at(Vec3(3, 0, 0)), vertex_at(Vec3(6, 0, 0))};
  for (int32_t v : collinear) ASSERT_LT(static_cast<size_t>(v), box.n_vertices());
  Mesh input;
  input.vertices = box.vertices;
  std::string text;
  for (size_t f = 0; f < box.n_faces(); ++f) {
    if (f % 5 == 0) {
      input.faces.push_back({box.faces[f][0], box.faces[f][0], box.faces[f][1]});  // repeated corner
      text += "99\n";
    }
    if (f % 7 == 3) {
      input.faces.push_back(collinear);  // zero area
      text += "98\n";
    }
    input.faces.push_back(box.faces[f]);
    text += f < 16 ? "5\n" : "7\n";
  }
  testing_util::write_bytes(dir.file("labels.txt"), text);
  Mesh cleaned = input;
  const CleanReport report = clean_mesh(cleaned);
  ASSERT_EQ(cleaned.n_faces(), box.n_faces());
  SegmentOptions options;
  options.mode = SegmentMode::labels;
  options.labels_path = dir.file("labels.txt");
  auto seg = segment_mesh(cleaned, options, report.input_face, report.n_input_faces);
  ASSERT_TRUE(seg.ok()) << seg.status().message();
  std::vector<int32_t> expected(box.n_faces());
  for (size_t f = 0; f < box.n_faces(); ++f) expected[f] = f < 8 ? 0 : (f < 16 ? 1 : 2);
  EXPECT_EQ(seg->n_patches, 3);
  EXPECT_EQ(seg->labels, expected);
  // The file counts the input's faces, not the cleaned mesh's.
  auto cleaned_count = segment_mesh(cleaned, options);
  ASSERT_FALSE(cleaned_count.ok());
  EXPECT_EQ(cleaned_count.status().message(),
            dir.file("labels.txt") + ": more labels than the mesh's " + std::to_string(box.n_faces()) + " faces");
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

// ---- point clouds: segmented over their neighbour graph (build_point_graph) ----

// `n` points uniform on the unit sphere, with their exact normals.
PointCloud sphere_cloud(size_t n, uint64_t seed) {
  PointCloud cloud;
  Rng rng(seed);
  while (cloud.points.size() < n) {
    const Vec3 d(rng.uniform() * 2 - 1, rng.uniform() * 2 - 1, rng.uniform() * 2 - 1);
    if (d.norm() < 1e-3 || d.norm() > 1) continue;
    cloud.points.push_back(d.normalized());
    cloud.normals.push_back(d.normalized());
  }
  return cloud;
}

// Spot's surface sampled, with the faces' normals.
PointCloud spot_cloud(size_t n) {
  auto samples = sample_surface(load_clean("spot.obj"), n, 7);
  EXPECT_TRUE(samples.ok());
  PointCloud cloud;
  if (samples.ok()) {
    cloud.points = samples->points;
    cloud.normals = samples->normals;
  }
  return cloud;
}

// Connected pieces of the graph within each label (every face one label: the graph's components).
std::vector<int32_t> graph_pieces(const FaceGraph& g, const std::vector<int32_t>& labels, int32_t* n_pieces) {
  std::vector<int32_t> piece(g.n_faces(), -1);
  int32_t count = 0;
  for (size_t s = 0; s < g.n_faces(); ++s) {
    if (piece[s] >= 0) continue;
    std::vector<int32_t> stack{static_cast<int32_t>(s)};
    piece[s] = count;
    while (!stack.empty()) {
      const int32_t f = stack.back();
      stack.pop_back();
      for (int32_t k = g.offsets[f]; k < g.offsets[f + 1]; ++k) {
        const int32_t h = g.links[k].face;
        if (piece[h] < 0 && labels[h] == labels[f]) {
          piece[h] = count;
          stack.push_back(h);
        }
      }
    }
    ++count;
  }
  *n_pieces = count;
  return piece;
}

// The graph links each point to its k nearest (found here by brute force) and to the points that
// have it among theirs, and to nothing else; both ways, with half the distance as the edge length
// and the normals' dot as the dihedral. A sampled sphere's graph (8 nearest) is connected.
TEST(PointGraph, SymmetricKNearestNeighboursConnectedOnASphere) {
  const PointCloud cloud = sphere_cloud(1500, 1);
  const Mesh elements = surface_elements(cloud);
  const size_t n = cloud.points.size();
  for (const int k : {4, 8}) {
    const FaceGraph g = build_point_graph(elements, cloud.normals, k);
    ASSERT_EQ(g.n_faces(), n) << k;
    ASSERT_EQ(g.offsets.size(), n + 1) << k;
    ASSERT_EQ(static_cast<size_t>(g.offsets[n]), g.links.size()) << k;
    std::vector<std::set<int32_t>> nearest(n), linked(n);
    std::vector<int32_t> others;
    for (size_t f = 0; f < n; ++f) {
      EXPECT_LT((g.centroids[f] - cloud.points[f]).norm(), 1e-12) << "a face stands for its point";
      others.resize(n);
      std::iota(others.begin(), others.end(), 0);
      others.erase(others.begin() + static_cast<std::ptrdiff_t>(f));
      std::partial_sort(others.begin(), others.begin() + k, others.end(), [&](int32_t a, int32_t b) {
        return (g.centroids[a] - g.centroids[f]).squaredNorm() < (g.centroids[b] - g.centroids[f]).squaredNorm();
      });
      nearest[f].insert(others.begin(), others.begin() + k);
      for (int32_t l = g.offsets[f]; l < g.offsets[f + 1]; ++l) {
        const FaceLink& link = g.links[l];
        ASSERT_NE(static_cast<size_t>(link.face), f) << "no link to itself";
        if (l > g.offsets[f]) {
          EXPECT_LT(g.links[l - 1].face, link.face) << "sorted, no duplicate";
        }
        linked[f].insert(link.face);
        const double distance = (cloud.points[link.face] - cloud.points[f]).norm();
        EXPECT_NEAR(link.edge_length, 0.5 * distance, 1e-6 * distance);
        EXPECT_NEAR(link.cos_dihedral, cloud.normals[f].dot(cloud.normals[link.face]), 1e-6);
      }
    }
    size_t asymmetric = 0, missing = 0, extra = 0;
    for (size_t f = 0; f < n; ++f) {
      EXPECT_GE(linked[f].size(), static_cast<size_t>(k));
      for (int32_t b : linked[f]) {
        asymmetric += linked[b].count(static_cast<int32_t>(f)) == 0;
        extra += nearest[f].count(b) == 0 && nearest[b].count(static_cast<int32_t>(f)) == 0;
      }
      for (int32_t b : nearest[f]) missing += linked[f].count(b) == 0;
    }
    EXPECT_EQ(asymmetric, 0u) << k;
    EXPECT_EQ(missing, 0u) << k;
    EXPECT_EQ(extra, 0u) << k;
    if (k == 8) {  // the default; 4 nearest may leave a few points in a group of their own
      int32_t n_components = 0;
      graph_pieces(g, std::vector<int32_t>(n, 0), &n_components);
      EXPECT_EQ(n_components, 1);
    }
  }
}

// A point cloud segmented and ordered as meshmosaic does it (src/pipeline/run.cpp load_cloud):
// auto patches hold at most --patch-faces points, random ones about as many on average, each
// patch connected over the graph; the patches' adjacency is the graph's, and the patch order is
// a breadth-first order of it from the lowest patch, so on a connected graph every patch after
// the first touches an earlier one.
TEST(Segmentation, PointCloudsInRandomAndAutoModes) {
  struct CloudCase {
    const char* name;
    PointCloud cloud;
  };
  const CloudCase clouds[] = {{"sphere", sphere_cloud(3000, 2)}, {"spot", spot_cloud(3000)}};
  const ModeCase modes[] = {{"auto", 300}, {"auto", 1000}, {"random", 300}, {"random", 700}};
  for (const CloudCase& c : clouds) {
    const Mesh elements = surface_elements(c.cloud);
    const size_t n = elements.n_faces();
    ASSERT_EQ(n, c.cloud.points.size()) << c.name;
    const FaceGraph g = build_point_graph(elements, c.cloud.normals);
    int32_t n_components = 0;
    graph_pieces(g, std::vector<int32_t>(n, 0), &n_components);
    if (std::string(c.name) == "sphere") {
      ASSERT_EQ(n_components, 1);
    }
    std::vector<int32_t> identity(n);
    std::iota(identity.begin(), identity.end(), 0);
    for (const ModeCase& mc : modes)
      for (const uint64_t seed : {uint64_t(1), uint64_t(2)}) {
        const std::string what = std::string(c.name) + " " + mc.mode + " " + std::to_string(mc.patch_faces) +
                                 " seed " + std::to_string(seed);
        auto options = parse_segment_mode(mc.mode);
        ASSERT_TRUE(options.ok());
        options->patch_faces = mc.patch_faces;
        options->seed = seed;
        auto seg = segment_mesh(elements, *options, identity, n, &g);
        ASSERT_TRUE(seg.ok()) << what << ": " << seg.status().message();
        ASSERT_EQ(seg->labels.size(), n) << what;
        std::vector<int> size(seg->n_patches, 0);
        for (int32_t l : seg->labels) {
          ASSERT_GE(l, 0) << what;
          ASSERT_LT(l, seg->n_patches) << what;
          ++size[l];
        }
        for (int s : size) EXPECT_GT(s, 0) << what;  // labels are compact
        // Connected over the graph, except where a component too small to stand alone joined a
        // patch (auto): none does on a connected graph.
        int32_t n_pieces = 0;
        const std::vector<int32_t> piece = graph_pieces(g, seg->labels, &n_pieces);
        std::vector<std::set<int32_t>> pieces_of(seg->n_patches);
        for (size_t f = 0; f < n; ++f) pieces_of[seg->labels[f]].insert(piece[f]);
        for (int32_t l = 0; l < seg->n_patches; ++l) {
          if (std::string(mc.mode) == "random" || n_components == 1) {
            EXPECT_EQ(pieces_of[l].size(), 1u) << what << " patch " << l;
          }
          if (std::string(mc.mode) == "auto" && pieces_of[l].size() == 1) {
            EXPECT_LE(size[l], mc.patch_faces) << what << " patch " << l;
          }
        }
        if (std::string(mc.mode) == "random") {
          // N_seg = round(N / patch_faces x U[0.5, 2.5]) cells at least, each a patch or more.
          EXPECT_GE(seg->n_patches, std::lround(0.5 * static_cast<double>(n) / mc.patch_faces)) << what;
        } else {
          EXPECT_GE(seg->n_patches, static_cast<int32_t>((n + mc.patch_faces - 1) / mc.patch_faces)) << what;
        }

        const auto patches = describe_patches(elements, seg->labels, seg->n_patches, &g);
        ASSERT_EQ(patches.size(), static_cast<size_t>(seg->n_patches)) << what;
        std::vector<std::set<int32_t>> adjacent(seg->n_patches);
        for (size_t f = 0; f < n; ++f)
          for (int32_t k = g.offsets[f]; k < g.offsets[f + 1]; ++k)
            if (seg->labels[g.links[k].face] != seg->labels[f]) adjacent[seg->labels[f]].insert(seg->labels[g.links[k].face]);
        for (int32_t p = 0; p < seg->n_patches; ++p)
          EXPECT_EQ(patches[p].neighbours, std::vector<int32_t>(adjacent[p].begin(), adjacent[p].end())) << what;

        for (int up = 0; up < 3; ++up) {
          const auto order = bfs_patch_order(patches, up);
          ASSERT_EQ(order.size(), patches.size()) << what;
          std::vector<int32_t> position(patches.size(), -1);
          for (size_t i = 0; i < order.size(); ++i) {
            ASSERT_GE(order[i], 0) << what;
            ASSERT_LT(order[i], seg->n_patches) << what;
            ASSERT_EQ(position[order[i]], -1) << what << ": patch " << order[i] << " twice";
            position[order[i]] = static_cast<int32_t>(i);
          }
          for (const PatchInfo& q : patches) EXPECT_LE(patches[order[0]].centroid[up], q.centroid[up]) << what;
          // Breadth first: a patch's parent (its earliest neighbour in the order) comes before it,
          // and parents come in the order of their children. A patch with no earlier neighbour
          // starts a component of the adjacency: only the first when the graph is connected.
          int32_t last_parent = -1, restarts = 0;
          for (size_t i = 0; i < order.size(); ++i) {
            int32_t parent = static_cast<int32_t>(order.size());
            for (int32_t q : patches[order[i]].neighbours) parent = std::min(parent, position[q]);
            if (parent >= static_cast<int32_t>(i)) {
              ++restarts;
              continue;
            }
            EXPECT_GE(parent, last_parent) << what << " up " << up << ": not breadth first at " << i;
            last_parent = parent;
          }
          if (n_components == 1) {
            EXPECT_EQ(restarts, 1) << what << " up " << up;
          }
          EXPECT_LE(restarts, n_components) << what << " up " << up;
        }
      }
  }
}

}  // namespace
}  // namespace mm
