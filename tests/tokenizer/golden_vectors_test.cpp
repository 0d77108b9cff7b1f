// The worked examples of spec A.13, each checked against the values DeepMesh's own code gave.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <vector>

#include "meshmosaic/tokenizer/tokenizer.h"

namespace mm {
namespace {

GridMesh grid_mesh(std::vector<GridCoord> v, std::vector<Face> f) {
  GridMesh m;
  m.vertices = std::move(v);
  m.faces = std::move(f);
  return m;
}

std::vector<Token> serialize_tokens(const GridMesh& m) {
  auto s = serialize(m);
  EXPECT_TRUE(s.ok()) << s.status().message();
  return s.ok() ? s->tokens : std::vector<Token>{};
}

// Decoded faces as vertex indices of `m` (matched by grid cell), in decode order.
std::vector<Face> decoded_faces(const GridMesh& m, const std::vector<Token>& tokens) {
  const Detokenized d = detokenize(tokens);
  std::vector<Face> faces;
  for (size_t f = 0; f < d.n_faces(); ++f) {
    Face t{};
    for (int c = 0; c < 3; ++c) {
      const auto it = std::find(m.vertices.begin(), m.vertices.end(), d.corners[3 * f + c]);
      t[c] = it == m.vertices.end() ? -1 : static_cast<int32_t>(it - m.vertices.begin());
    }
    faces.push_back(t);
  }
  return faces;
}

TEST(GoldenVectors, TetrahedronFullPipeline) {
  Mesh mesh;
  mesh.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  mesh.faces = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
  auto pre = deepmesh_preprocess(mesh);
  ASSERT_TRUE(pre.ok()) << pre.status().message();
  // File-frame cells after to_mesh(transpose=True).
  const std::vector<GridCoord> cells = {{12, 12, 12}, {12, 12, 499}, {499, 12, 12}, {12, 499, 12}};
  EXPECT_EQ(pre->mesh.vertices, cells);
  const std::vector<Face> faces = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
  EXPECT_EQ(pre->mesh.faces, faces);
  // Sorted vertices are the original vertices 0, 3, 1, 2.
  EXPECT_EQ(pre->vertex_map, (std::vector<int32_t>{0, 2, 3, 1}));

  auto fans = build_fans(pre->mesh);
  ASSERT_TRUE(fans.ok());
  ASSERT_EQ(fans->fans.size(), 2u);
  EXPECT_EQ(fans->fans[0].centre, 0);
  EXPECT_EQ(fans->fans[0].path, (std::vector<int32_t>{1, 3, 2, 1}));
  EXPECT_EQ(fans->fans[1].centre, 1);
  EXPECT_EQ(fans->fans[1].path, (std::vector<int32_t>{2, 3}));

  auto tok = tokenize(mesh);
  ASSERT_TRUE(tok.ok());
  const std::vector<Token> expected = {0,  64,  3852, 3,    71, 3843, 12, 120, 3708, 48, 512, 1548,
                                       3,  71,  3843, 4675, 71, 3843, 48, 512, 1548, 12, 120, 3708};
  EXPECT_EQ(tok->serialization.tokens, expected);
  EXPECT_EQ(tok->serialization.stats.faces, 4u);
  EXPECT_EQ(tok->serialization.stats.fans, 2u);
  EXPECT_EQ(decoded_faces(pre->mesh, expected),
            (std::vector<Face>{{0, 1, 3}, {0, 3, 2}, {0, 2, 1}, {1, 2, 3}}));
}

TEST(GoldenVectors, TetrahedronWindingInsideAFan) {
  // A fan takes its orientation from its first triangle (c, path0, path1) alone: flipping another
  // face of the fan gives the same tokens (A.11), flipping the deciding one reverses the fan.
  const std::vector<Token> expected = {0,  64,  3852, 3,    71, 3843, 12, 120, 3708, 48, 512, 1548,
                                       3,  71,  3843, 4675, 71, 3843, 48, 512, 1548, 12, 120, 3708};
  Mesh mesh;
  mesh.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  mesh.faces = {{0, 2, 1}, {0, 1, 3}, {0, 2, 3}, {1, 2, 3}};  // input face 2 flipped
  auto tok = tokenize(mesh);
  ASSERT_TRUE(tok.ok());
  EXPECT_EQ(tok->serialization.tokens, expected);

  mesh.faces = {{0, 2, 1}, {0, 3, 1}, {0, 3, 2}, {1, 2, 3}};  // input face 1 = sorted face 0 flipped
  tok = tokenize(mesh);
  ASSERT_TRUE(tok.ok());
  ASSERT_EQ(tok->serialization.fans.size(), 2u);
  EXPECT_EQ(tok->serialization.fans[0].path, (std::vector<int32_t>{1, 2, 3, 1}));
  EXPECT_NE(tok->serialization.tokens, expected);
}

TEST(GoldenVectors, QuadInOneCell) {
  const GridMesh m = grid_mesh({{100, 200, 300}, {101, 200, 300}, {100, 201, 300}, {101, 201, 301}},
                               {{0, 1, 2}, {1, 3, 2}});
  auto fans = build_fans(m);
  ASSERT_TRUE(fans.ok());
  ASSERT_EQ(fans->fans.size(), 1u);
  EXPECT_EQ(fans->fans[0].centre, 1);
  EXPECT_EQ(fans->fans[0].path, (std::vector<int32_t>{3, 2, 0}));
  const std::vector<Token> tokens = serialize_tokens(m);
  EXPECT_EQ(tokens, (std::vector<Token>{6, 482, 1996, 2013, 1756, 1740}));
  EXPECT_EQ(decoded_faces(m, tokens), (std::vector<Face>{{1, 3, 2}, {1, 2, 0}}));
}

TEST(GoldenVectors, BowTie) {
  const GridMesh m = grid_mesh(
      {{256, 256, 256}, {260, 256, 256}, {260, 260, 256}, {250, 256, 256}, {250, 250, 256}},
      {{0, 1, 2}, {0, 3, 4}});
  const std::vector<Token> tokens = serialize_tokens(m);
  EXPECT_EQ(tokens, (std::vector<Token>{42, 64, 576, 1600, 1664, 4714, 64, 576, 26, 512, 3136, 22,
                                        568, 3296}));
  auto fans = build_fans(m);
  ASSERT_TRUE(fans.ok());
  ASSERT_EQ(fans->fans.size(), 2u);
  EXPECT_EQ(fans->fans[0].centre, 0);
  EXPECT_EQ(fans->fans[1].centre, 0);
  const auto faces = decoded_faces(m, tokens);
  EXPECT_EQ(faces, (std::vector<Face>{{0, 1, 2}, {0, 3, 4}}));
}

TEST(GoldenVectors, OpenStrip) {
  const GridMesh m = grid_mesh(
      {{10, 10, 10}, {200, 10, 10}, {10, 200, 10}, {200, 200, 10}, {400, 100, 300}},
      {{0, 1, 2}, {1, 3, 2}, {2, 3, 4}});
  auto fans = build_fans(m);
  ASSERT_TRUE(fans.ok());
  ASSERT_EQ(fans->fans.size(), 1u);
  EXPECT_EQ(fans->fans[0].centre, 2);
  EXPECT_EQ(fans->fans[0].path, (std::vector<int32_t>{0, 1, 3, 4}));
  EXPECT_EQ(serialize_tokens(m), (std::vector<Token>{4, 96, 3274, 0, 64, 3306, 16, 320, 2794, 20,
                                                     352, 2762, 50, 178, 652}));
}

TEST(GoldenVectors, ClosedSquarePyramid) {
  const GridMesh m = grid_mesh({{256, 256, 400}, {200, 200, 256}, {300, 200, 256}, {300, 300, 256},
                                {200, 300, 256}},
                               {{0, 1, 2}, {0, 2, 3}, {0, 3, 4}, {0, 4, 1}, {1, 3, 2}, {1, 4, 3}});
  auto fans = build_fans(m);
  ASSERT_TRUE(fans.ok());
  ASSERT_EQ(fans->fans.size(), 2u);
  EXPECT_EQ(fans->fans[0].centre, 0);
  EXPECT_EQ(fans->fans[0].path, (std::vector<int32_t>{1, 2, 3, 4, 1}));
  EXPECT_EQ(fans->fans[1].centre, 1);
  EXPECT_EQ(fans->fans[1].path, (std::vector<int32_t>{4, 3, 2}));
  EXPECT_EQ(serialize_tokens(m),
            (std::vector<Token>{43, 65, 576, 22, 352, 2752, 38, 224, 3776, 42, 208, 3840, 26, 336, 2816,
                                22, 352, 2752, 4694, 352, 2752, 26, 336, 2816, 42, 208, 3840, 38, 224,
                                3776}));
}

TEST(GoldenVectors, DoubleSidedTriangle) {
  const GridMesh m = grid_mesh({{10, 10, 10}, {200, 10, 10}, {10, 200, 10}}, {{0, 1, 2}, {0, 2, 1}});
  auto fans = build_fans(m);
  ASSERT_TRUE(fans.ok());
  ASSERT_EQ(fans->fans.size(), 1u);
  EXPECT_EQ(fans->fans[0].centre, 0);
  EXPECT_EQ(fans->fans[0].path, (std::vector<int32_t>{1, 2, 1}));
  const std::vector<Token> tokens = serialize_tokens(m);
  EXPECT_EQ(tokens, (std::vector<Token>{0, 64, 3306, 16, 320, 2794, 4, 96, 3274, 16, 320, 2794}));
  EXPECT_EQ(decoded_faces(m, tokens), (std::vector<Face>{{0, 1, 2}, {0, 2, 1}}));

  // sample.py post-processing keeps only the first of the pair.
  const PostprocessedMesh post = postprocess_decoded(detokenize(tokens).soup());
  ASSERT_EQ(post.mesh.faces.size(), 1u);
  EXPECT_EQ(post.report.duplicate_faces, 1u);
  EXPECT_EQ(post.mesh.vertices.size(), 3u);
  const Face& f = post.mesh.faces[0];
  EXPECT_EQ(post.mesh.vertices[f[0]], undiscretize(m.vertices[0]));
  EXPECT_EQ(post.mesh.vertices[f[1]], undiscretize(m.vertices[1]));
  EXPECT_EQ(post.mesh.vertices[f[2]], undiscretize(m.vertices[2]));
}

TEST(GoldenVectors, DegenerateDecodedTriangleIsKept) {
  // Soup of [[0,0,1],[0,1,2]] after merging: the first face has two corners in one cell.
  Mesh soup;
  const Vec3 a = undiscretize(GridCoord{10, 10, 10}), b = undiscretize(GridCoord{200, 10, 10}),
             c = undiscretize(GridCoord{10, 200, 10});
  soup.vertices = {a, a, b, a, b, c};
  soup.faces = {{0, 1, 2}, {3, 4, 5}};
  const PostprocessedMesh post = postprocess_decoded(soup);
  EXPECT_EQ(post.mesh.vertices.size(), 3u);
  EXPECT_EQ(post.mesh.faces, (std::vector<Face>{{0, 0, 1}, {0, 1, 2}}));
  EXPECT_EQ(post.report.degenerate_faces, 1u);
}

TEST(GoldenVectors, PreprocessingCollapse) {
  // quantize_process_mesh at 9 bits works in the permuted frame: feed the example's V as
  // (z, x, y) = V so that the permutation produces V itself, and skip centring/scaling.
  const std::vector<Vec3> v = {{0, 0, 0}, {0.001, 0, 0}, {0.5, 0, 0}, {0, 0.5, 0}, {0.5, 0.5, 0},
                               {0.5, 0.5, 0}};
  Mesh mesh;
  for (const Vec3& p : v) mesh.vertices.push_back(Vec3(p[1], p[2], p[0]));
  mesh.faces = {{0, 2, 3}, {1, 2, 3}, {0, 1, 3}, {2, 4, 3}, {2, 5, 3}};
  auto pre = deepmesh_preprocess(mesh, PreprocessFrame::given);
  ASSERT_TRUE(pre.ok());
  // Example cells (permuted frame) (256,256,256), (384,256,256), (256,384,256), (384,384,256),
  // written back in the file frame as (c1, c2, c0).
  EXPECT_EQ(pre->mesh.vertices, (std::vector<GridCoord>{{256, 256, 256}, {256, 256, 384},
                                                        {384, 256, 256}, {384, 256, 384}}));
  EXPECT_EQ(pre->mesh.faces, (std::vector<Face>{{0, 1, 2}, {0, 1, 2}, {1, 3, 2}, {1, 3, 2}}));
  EXPECT_EQ(pre->report.merged_vertices, 2u);
  EXPECT_EQ(pre->report.dropped_faces, 1u);
  EXPECT_EQ(pre->report.unreferenced_vertices, 0u);
  EXPECT_EQ(pre->face_source, (std::vector<int32_t>{0, 1, 3, 4}));
}

TEST(GoldenVectors, MalformedSegmentOffsetBeforeBlock) {
  // Segment [0, 600]: block state is still 0, so k = (-16, 1, 8).
  EXPECT_EQ(vocab::grid_from_tokens(0, 0, 600), (GridCoord{-16, 1, 8}));
  EXPECT_EQ(undiscretize(-16), -1.060546875f);
  EXPECT_EQ(undiscretize(1), -0.994140625f);
  EXPECT_EQ(undiscretize(8), -0.966796875f);
  const std::vector<Token> tokens = {0, 600};
  const Detokenized d = detokenize(tokens);
  EXPECT_EQ(d.n_faces(), 0u);  // one vertex: no face, and no exception (Python would raise)
  EXPECT_EQ(d.stats.segments, 1u);
  EXPECT_EQ(d.stats.dropped_segments, 1u);
  EXPECT_EQ(d.stats.dropped_vertices, 1u);
  EXPECT_EQ(d.stats.outside_vertices, 1u);
  // With three such vertices the face comes out, outside [-1, 1].
  const Detokenized d3 = detokenize(std::vector<Token>{0, 600, 601, 602});
  ASSERT_EQ(d3.n_faces(), 1u);
  EXPECT_EQ(d3.corners[0], (GridCoord{-16, 1, 8}));
  const Mesh soup = d3.soup();
  EXPECT_EQ(soup.vertices[0], Vec3(-1.060546875, -0.994140625, -0.966796875));
}

}  // namespace
}  // namespace mm
