// Randomised checks: the fast serializer and preprocessing against literal transcriptions of the
// spec (reference_impl.h), round trips, and random token streams into the detokenizer.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <span>
#include <map>
#include <numeric>
#include <set>
#include <vector>

#include "meshmosaic/core/random.h"
#include "meshmosaic/tokenizer/tokenizer.h"
#include "../mesh/shapes.h"
#include "reference_impl.h"

namespace mm {
namespace {

// Distinct random cells; `spread` small keeps vertices in few L1/L2 cells (more compression).
std::vector<GridCoord> random_cells(Rng& rng, size_t n, int32_t spread) {
  std::set<GridCoord> seen;
  std::vector<GridCoord> out;
  const int32_t base = static_cast<int32_t>(rng.below(static_cast<uint64_t>(512 - spread + 1)));
  while (out.size() < n) {
    GridCoord k;
    for (int32_t& c : k) c = base + static_cast<int32_t>(rng.below(static_cast<uint64_t>(spread)));
    if (seen.insert(k).second) out.push_back(k);
  }
  return out;
}

// Random triangles over a small vertex pool: shared vertices, non-manifold edges and vertices,
// duplicates, double-sided pairs and (optionally) faces with a repeated index.
GridMesh random_soup(Rng& rng, bool repeated_index) {
  GridMesh m;
  const size_t nv = 3 + rng.below(14);
  m.vertices = random_cells(rng, nv, rng.below(2) ? 512 : 40);
  const size_t nf = 1 + rng.below(40);
  for (size_t i = 0; i < nf; ++i) {
    Face f;
    do {
      for (int32_t& c : f) c = static_cast<int32_t>(rng.below(nv));
    } while (!repeated_index && (f[0] == f[1] || f[1] == f[2] || f[0] == f[2]));
    m.faces.push_back(f);
    const uint64_t r = rng.below(10);
    if (r == 0) m.faces.push_back(f);                       // duplicate
    if (r == 1) m.faces.push_back({f[0], f[2], f[1]});      // double-sided
  }
  return m;
}

// A triangulated torus grid (closed, manifold, consistently wound), random diagonals, random face
// order, optionally random winding flips and holes.
GridMesh random_torus(Rng& rng, bool flips, bool holes) {
  const int nu = 3 + static_cast<int>(rng.below(10)), nv = 3 + static_cast<int>(rng.below(10));
  GridMesh m;
  std::set<GridCoord> seen;
  for (int i = 0; i < nu; ++i) {
    for (int j = 0; j < nv; ++j) {
      const double a = 2 * 3.14159265358979 * i / nu, b = 2 * 3.14159265358979 * j / nv;
      const double x = (0.6 + 0.3 * std::cos(b)) * std::cos(a), y = (0.6 + 0.3 * std::cos(b)) * std::sin(a),
                   z = 0.3 * std::sin(b);
      GridCoord k = discretize(Vec3(x, y, z));
      while (!seen.insert(k).second) ++k[2];  // keep cells distinct
      m.vertices.push_back(k);
    }
  }
  m.faces = test_shapes::torus_grid_faces(nu, nv, rng);
  for (Face& f : m.faces) {
    const int r = static_cast<int>(rng.below(3));
    std::rotate(f.begin(), f.begin() + r, f.end());
    if (flips && rng.below(4) == 0) std::swap(f[1], f[2]);
  }
  if (holes) {
    std::vector<Face> kept;
    for (const Face& f : m.faces) {
      if (rng.below(5) != 0) kept.push_back(f);
    }
    if (!kept.empty()) m.faces = kept;
  }
  return m;
}

// Many faces around one vertex that share no edge (repeated fans around the same centre), plus
// a fan that is a real disk.
GridMesh star(Rng& rng) {
  GridMesh m;
  const size_t n = 2 + rng.below(12);
  m.vertices = random_cells(rng, 1 + 2 * n + 6, 512);
  for (size_t i = 0; i < n; ++i) m.faces.push_back({0, static_cast<int32_t>(1 + 2 * i), static_cast<int32_t>(2 + 2 * i)});
  const auto b = static_cast<int32_t>(1 + 2 * n);
  for (int32_t i = 0; i < 6; ++i) m.faces.push_back({0, b + i, b + (i + 1) % 6});
  for (size_t i = m.faces.size(); i > 1; --i) std::swap(m.faces[i - 1], m.faces[rng.below(i)]);
  return m;
}

std::array<GridCoord, 3> sorted_corners(GridCoord a, GridCoord b, GridCoord c) {
  std::array<GridCoord, 3> t = {a, b, c};
  std::sort(t.begin(), t.end());
  return t;
}

// The cyclic rotation starting at the smallest corner (orientation kept).
std::array<GridCoord, 3> canonical_rotation(GridCoord a, GridCoord b, GridCoord c) {
  std::array<GridCoord, 3> t = {a, b, c};
  const auto m = std::min_element(t.begin(), t.end()) - t.begin();
  std::rotate(t.begin(), t.begin() + m, t.end());
  return t;
}

bool valid_face(const Face& f) { return f[0] != f[1] && f[1] != f[2] && f[0] != f[2]; }

void check_mesh_against_reference(const GridMesh& m, bool consistent_manifold) {
  auto fast = build_fans(m);
  ASSERT_TRUE(fast.ok()) << fast.status().message();
  const std::vector<Fan> slow = reference::fans(m);
  ASSERT_EQ(fast->fans.size(), slow.size());
  size_t n_valid = 0, n_fan_faces = 0;
  for (const Face& f : m.faces) n_valid += valid_face(f) ? 1 : 0;
  for (size_t i = 0; i < slow.size(); ++i) {
    ASSERT_EQ(fast->fans[i].centre, slow[i].centre) << "fan " << i;
    ASSERT_EQ(fast->fans[i].path, slow[i].path) << "fan " << i;
    n_fan_faces += slow[i].path.size() - 1;
  }
  EXPECT_EQ(n_fan_faces, n_valid);
  EXPECT_EQ(fast->dropped_faces, m.faces.size() - n_valid);

  const std::vector<Token> tokens = emit_tokens(m, fast->fans);
  ASSERT_EQ(tokens, reference::emit(m, slow));

  // Decode: same corners as the literal decoder; unoriented face multiset preserved.
  const Detokenized d = detokenize(tokens);
  ASSERT_EQ(d.corners, reference::deserialize(tokens));
  EXPECT_EQ(d.stats.ignored_tokens, 0u);
  EXPECT_EQ(d.stats.dropped_segments, 0u);
  EXPECT_EQ(d.stats.outside_vertices, 0u);
  std::multiset<std::array<GridCoord, 3>> in_faces, out_faces, in_oriented, out_oriented;
  for (const Face& f : m.faces) {
    if (!valid_face(f)) continue;
    in_faces.insert(sorted_corners(m.vertices[f[0]], m.vertices[f[1]], m.vertices[f[2]]));
    in_oriented.insert(canonical_rotation(m.vertices[f[0]], m.vertices[f[1]], m.vertices[f[2]]));
  }
  for (size_t f = 0; f < d.n_faces(); ++f) {
    out_faces.insert(sorted_corners(d.corners[3 * f], d.corners[3 * f + 1], d.corners[3 * f + 2]));
    out_oriented.insert(canonical_rotation(d.corners[3 * f], d.corners[3 * f + 1], d.corners[3 * f + 2]));
  }
  EXPECT_EQ(in_faces, out_faces);
  if (consistent_manifold) {
    EXPECT_EQ(in_oriented, out_oriented);
  }

  // The grammar accepts the serializer's output (vertices are distinct cells here).
  TokenGrammar g;
  for (size_t i = 0; i < tokens.size(); ++i) {
    ASSERT_TRUE(g.accept(tokens[i])) << "token " << i << " = " << tokens[i];
  }
  if (!tokens.empty()) {
    EXPECT_TRUE(g.accept(vocab::eos));
  }
}

TEST(Property, RandomSoupsMatchTheLiteralTraversal) {
  Rng rng(1234);
  for (int iter = 0; iter < 400; ++iter) {
    SCOPED_TRACE(iter);
    check_mesh_against_reference(random_soup(rng, false), false);
    if (HasFatalFailure()) return;
  }
}

TEST(Property, RepeatedIndexFacesAreSkipped) {
  Rng rng(77);
  for (int iter = 0; iter < 200; ++iter) {
    SCOPED_TRACE(iter);
    GridMesh m = random_soup(rng, true);
    m.faces.push_back({0, 0, 1});
    check_mesh_against_reference(m, false);
    if (HasFatalFailure()) return;
  }
}

TEST(Property, ToriMatchAndKeepOrientation) {
  Rng rng(99);
  for (int iter = 0; iter < 150; ++iter) {
    SCOPED_TRACE(iter);
    const int kind = iter % 3;
    check_mesh_against_reference(random_torus(rng, kind == 1, kind == 2), kind != 1);
    if (HasFatalFailure()) return;
  }
}

TEST(Property, StarsAroundOneVertex) {
  Rng rng(5);
  for (int iter = 0; iter < 150; ++iter) {
    SCOPED_TRACE(iter);
    check_mesh_against_reference(star(rng), false);
    if (HasFatalFailure()) return;
  }
}

Mesh random_float_mesh(Rng& rng) {
  Mesh m;
  // Points on a coarse random lattice plus tiny jitter: many land in one cell and merge.
  const size_t nv = 1 + rng.below(30);
  const double scale = std::pow(10.0, static_cast<double>(rng.below(7)) - 3.0);
  const double lattice = rng.below(2) ? 0.001 : 0.2;
  for (size_t i = 0; i < nv; ++i) {
    Vec3 p;
    for (int a = 0; a < 3; ++a) {
      p[a] = (static_cast<double>(rng.below(8)) * lattice + (rng.uniform() - 0.5) * 1e-5) * scale;
    }
    m.vertices.push_back(p);
    if (rng.below(6) == 0) m.vertices.push_back(p);  // exact duplicate
  }
  const size_t nf = rng.below(40);
  for (size_t i = 0; i < nf; ++i) {
    Face f;
    for (int32_t& c : f) c = static_cast<int32_t>(rng.below(m.vertices.size()));
    m.faces.push_back(f);
    if (rng.below(8) == 0) m.faces.push_back(f);
  }
  return m;
}

TEST(Property, PreprocessingMatchesTheLiteralChain) {
  Rng rng(4242);
  for (int iter = 0; iter < 500; ++iter) {
    SCOPED_TRACE(iter);
    const Mesh mesh = random_float_mesh(rng);
    for (bool normalize : {true, false}) {
      Mesh input = mesh;
      if (!normalize) {
        for (Vec3& p : input.vertices) p = p.cwiseMin(1.5).cwiseMax(-1.5);
      }
      auto pre = deepmesh_preprocess(input, normalize ? PreprocessFrame::normalize : PreprocessFrame::given);
      ASSERT_TRUE(pre.ok());
      const GridMesh ref = reference::preprocess(input, normalize);
      ASSERT_EQ(pre->mesh.vertices, ref.vertices);
      ASSERT_EQ(pre->mesh.faces, ref.faces);
      // Report and maps are consistent with the result.
      EXPECT_EQ(pre->face_source.size(), pre->mesh.faces.size());
      for (size_t f = 0; f < pre->mesh.faces.size(); ++f) {
        const Face& src = input.faces[pre->face_source[f]];
        std::array<int32_t, 3> a = pre->mesh.faces[f], b = {pre->vertex_map[src[0]], pre->vertex_map[src[1]],
                                                             pre->vertex_map[src[2]]};
        std::sort(a.begin(), a.end());
        std::sort(b.begin(), b.end());
        EXPECT_EQ(a, b);
      }
      EXPECT_EQ(pre->report.dropped_faces + pre->mesh.faces.size(), input.faces.size());
      // And the chain tokenizes.
      auto tok = serialize(pre->mesh);
      ASSERT_TRUE(tok.ok());
      EXPECT_EQ(tok->stats.faces, pre->mesh.faces.size());
    }
  }
}

std::vector<Token> random_stream(Rng& rng) {
  std::vector<Token> s;
  const size_t n = rng.below(60);
  const int mode = static_cast<int>(rng.below(3));
  for (size_t i = 0; i < n; ++i) {
    if (mode == 0) {
      s.push_back(static_cast<Token>(rng.below(4760)) - 10);  // anything, some out of range
    } else {
      // Mostly plausible ids, with P*, BOS, EOS and garbage sprinkled in.
      const uint64_t r = rng.below(20);
      if (r < 2) s.push_back(static_cast<Token>(rng.below(64)));
      else if (r < 5) s.push_back(64 + static_cast<Token>(rng.below(512)));
      else if (r < 15) s.push_back(576 + static_cast<Token>(rng.below(4096)));
      else if (r < 17) s.push_back(4672 + static_cast<Token>(rng.below(64)));
      else if (r == 17) s.push_back(mode == 1 ? vocab::bos : -7);
      else if (r == 18) s.push_back(vocab::eos);
      else s.push_back(mode == 1 ? 1 << 30 : std::numeric_limits<Token>::min());
    }
  }
  return s;
}

TEST(Property, RandomStreamsDecodeWithoutCrashing) {
  Rng rng(31337);
  for (int iter = 0; iter < 3000; ++iter) {
    SCOPED_TRACE(iter);
    const std::vector<Token> s = random_stream(rng);
    const std::vector<Token> copy = s;
    const Detokenized d = detokenize(s);
    ASSERT_EQ(s, copy);  // input untouched
    ASSERT_EQ(d.corners, reference::deserialize(s));
    ASSERT_EQ(d.corners.size(), 3 * d.n_faces());
    ASSERT_EQ(d.face_complete.size(), d.n_faces());
    EXPECT_TRUE(std::is_sorted(d.face_fan.begin(), d.face_fan.end()));
    size_t offsets = 0;
    for (Token t : s) offsets += vocab::token_type(t) == vocab::TokenType::offset ? 1 : 0;
    if (s.size() >= 2) {
      EXPECT_EQ(d.stats.vertices, offsets);
    }
    const size_t kept_vertices = d.stats.vertices - d.stats.dropped_vertices;
    const size_t kept_segments = d.stats.segments - d.stats.dropped_segments;
    EXPECT_EQ(d.stats.faces, kept_vertices - 2 * kept_segments);
    for (const GridCoord& k : d.corners) {
      for (int a = 0; a < 3; ++a) {
        EXPECT_GE(k[a], a == 0 ? -16 : 0);
        EXPECT_LE(k[a], 511);
      }
    }
    // Framing never fails either, and the soup has float32 cell centres.
    const Detokenized framed = decode_stream(s);
    const Mesh soup = framed.soup();
    for (const Vec3& p : soup.vertices) {
      for (int a = 0; a < 3; ++a) EXPECT_EQ(p[a], static_cast<double>(static_cast<float>(p[a])));
    }
    const PostprocessedMesh post = postprocess_decoded(soup, {.swap_xz = (iter % 2) == 1});
    EXPECT_LE(post.mesh.faces.size(), soup.faces.size());
  }
}

TEST(Property, TruncatedStreamsLoseOnlyTheCutFan) {
  Rng rng(8);
  for (int iter = 0; iter < 40; ++iter) {
    const GridMesh m = random_torus(rng, false, iter % 2 == 1);
    auto s = serialize(m);
    ASSERT_TRUE(s.ok());
    const std::vector<Token>& tokens = s->tokens;
    const Detokenized full = detokenize(tokens, {.stream_terminated = true});
    ASSERT_TRUE(std::all_of(full.face_complete.begin(), full.face_complete.end(), [](uint8_t c) { return c; }));
    for (size_t cut = 0; cut <= tokens.size(); cut += 1 + rng.below(7)) {
      const std::span<const Token> prefix(tokens.data(), cut);
      const Detokenized d = detokenize(prefix);
      ASSERT_LE(d.corners.size(), full.corners.size());
      ASSERT_TRUE(std::equal(d.corners.begin(), d.corners.end(), full.corners.begin()));
      // Complete faces are exactly those of the fans whose next P* is inside the prefix.
      size_t closed_fans = 0;
      for (size_t i = 1; i < cut; ++i) closed_fans += vocab::token_type(tokens[i]) == vocab::TokenType::fan_patch;
      for (size_t f = 0; f < d.n_faces(); ++f) {
        EXPECT_EQ(d.face_complete[f] != 0, static_cast<size_t>(d.face_fan[f]) < closed_fans);
      }
    }
  }
}

}  // namespace
}  // namespace mm
