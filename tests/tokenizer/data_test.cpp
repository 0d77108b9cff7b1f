// The real meshes of tests/data: DeepMesh's own tokens (golden files) and round trips.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <set>
#include <string>

#include "meshmosaic/mesh/io.h"
#include "meshmosaic/tokenizer/tokenizer.h"

namespace mm {
namespace {

const char* const kMeshes[] = {"boat", "bunny", "spot", "spot_quads", "suzanne", "teapot"};

std::string data(const std::string& name) { return std::string(MM_TEST_DATA_DIR) + "/" + name; }

class DataMesh : public ::testing::TestWithParam<const char*> {
 protected:
  void SetUp() override {
    auto m = read_mesh(data(std::string(GetParam()) + ".obj"));
    ASSERT_TRUE(m.ok()) << m.status().message();
    mesh_ = std::move(m).value();
  }
  Mesh mesh_;
};

TEST_P(DataMesh, MatchesDeepMeshTokensExactly) {
  auto golden = read_tokens(data(std::string("golden/") + GetParam() + ".tokens"));
  ASSERT_TRUE(golden.ok()) << golden.status().message();
  auto tok = tokenize(mesh_);
  ASSERT_TRUE(tok.ok()) << tok.status().message();
  const std::vector<Token>& mine = tok->serialization.tokens;
  ASSERT_EQ(mine.size(), golden->size());
  const auto diff = std::mismatch(mine.begin(), mine.end(), golden->begin());
  EXPECT_TRUE(diff.first == mine.end()) << "first difference at token " << (diff.first - mine.begin());
  EXPECT_EQ(tok->serialization.stats.tokens, golden->size());
}

TEST_P(DataMesh, RoundTripKeepsTheUnorientedFaceMultiset) {
  auto tok = tokenize(mesh_);
  ASSERT_TRUE(tok.ok());
  const GridMesh& pre = tok->mesh;
  std::multiset<std::array<GridCoord, 3>> in, out;
  for (const Face& f : pre.faces) {
    std::array<GridCoord, 3> t = {pre.vertices[f[0]], pre.vertices[f[1]], pre.vertices[f[2]]};
    std::sort(t.begin(), t.end());
    in.insert(t);
  }
  const Detokenized d = detokenize(tok->serialization.tokens);
  EXPECT_EQ(d.stats.ignored_tokens, 0u);
  EXPECT_EQ(d.stats.dropped_segments, 0u);
  EXPECT_EQ(d.stats.segments, tok->serialization.stats.fans);
  for (size_t f = 0; f < d.n_faces(); ++f) {
    std::array<GridCoord, 3> t = {d.corners[3 * f], d.corners[3 * f + 1], d.corners[3 * f + 2]};
    std::sort(t.begin(), t.end());
    out.insert(t);
  }
  EXPECT_EQ(in, out);

  // After merging and duplicate removal the mesh has the preprocessed vertex set.
  const PostprocessedMesh post = postprocess_decoded(d.soup());
  EXPECT_EQ(post.mesh.vertices.size(), pre.vertices.size());
  const std::set<std::array<GridCoord, 3>> unique_in(in.begin(), in.end());
  EXPECT_EQ(post.mesh.faces.size(), unique_in.size());
  // The grammar accepts DeepMesh's stream for this mesh.
  auto g = TokenGrammar::from_prefix(tok->serialization.tokens);
  ASSERT_TRUE(g.ok()) << g.status().message();
  EXPECT_TRUE(g->allows(vocab::eos));
}

TEST_P(DataMesh, EntryPointsAgreeOnAPreprocessedMesh) {
  auto tok = tokenize(mesh_);
  ASSERT_TRUE(tok.ok());
  // The preprocessed mesh in float (cell centres) is a fixed point of the in-frame chain, and its
  // raw serialization is the same stream.
  const Mesh centred = to_float_mesh(tok->mesh);
  auto in_frame = tokenize(centred, TokenizeMode::in_frame);
  ASSERT_TRUE(in_frame.ok());
  EXPECT_EQ(in_frame->mesh.vertices, tok->mesh.vertices);
  EXPECT_EQ(in_frame->mesh.faces, tok->mesh.faces);
  EXPECT_EQ(in_frame->serialization.tokens, tok->serialization.tokens);
  auto raw = tokenize(centred, TokenizeMode::raw);
  ASSERT_TRUE(raw.ok());
  EXPECT_EQ(raw->serialization.tokens, tok->serialization.tokens);
}

INSTANTIATE_TEST_SUITE_P(TestData, DataMesh, ::testing::ValuesIn(kMeshes),
                         [](const ::testing::TestParamInfo<const char*>& info) { return std::string(info.param); });

}  // namespace
}  // namespace mm
