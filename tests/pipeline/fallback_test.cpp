// Fit per patch and per mesh, --min-fit and --fallback decimate (docs/pipeline.md, "Fit and
// fallback"), with a hand-made generator: the oracle's answer (the tokenizer's tokens of the
// patch), except where a test damages it: shrunk to half its size (poor) or with a hole (fits, but
// leaves open edges).
#include <gtest/gtest.h>

#include <functional>

#include "../mesh/shapes.h"
#include "../mesh/test_util.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/mesh/preprocess.h"
#include "meshmosaic/pipeline/run.h"
#include "meshmosaic/tokenizer/serializer.h"

namespace mm {
namespace {

using testing_util::TempDir;

enum class Damage { none, shrink, hole };
// What to do to the patch generated `patch`-th (in the run's sequence) at `attempt`.
using DamagePlan = std::function<Damage(size_t patch, int attempt)>;

Mesh damaged(const Mesh& patch, Damage damage) {
  Mesh out = patch;
  if (damage == Damage::shrink) {
    for (Vec3& v : out.vertices) v *= 0.5;
  } else if (damage == Damage::hole) {
    // The face nearest the patch's centre goes: a hole away from its border.
    Vec3 centre = Vec3::Zero();
    for (const Vec3& v : out.vertices) centre += v / double(out.vertices.size());
    size_t nearest = 0;
    double best = 1e300;
    for (size_t f = 0; f < out.faces.size(); ++f) {
      const double d = (out.vertices[out.faces[f][0]] - centre).squaredNorm();
      if (d < best) best = d, nearest = f;
    }
    out.faces.erase(out.faces.begin() + std::ptrdiff_t(nearest));
  }
  return out;
}

class HandMadeGenerator final : public PatchGenerator {
 public:
  explicit HandMadeGenerator(DamagePlan plan) : plan_(std::move(plan)) {}

  Result<std::vector<std::vector<PatchResult>>> generate(std::span<const PatchRequest> requests, int) override {
    std::vector<std::vector<PatchResult>> out;
    for (const PatchRequest& request : requests) {
      const size_t patch = patches_++;
      std::vector<PatchResult>& candidates = out.emplace_back();
      for (int c = 0; c < request.candidates; ++c) {
        PatchResult result;
        for (;;) {
          MM_ASSIGN_OR_RETURN(Tokenization t, tokenize(damaged(*request.patch_local, plan_(patch, result.attempts - 1)),
                                                       TokenizeMode::in_frame));
          result.tokens = std::move(t.serialization.tokens);
          result.stop = StopReason::eos;
          if (request.accept(c, result) || result.attempts == request.max_attempts) break;
          ++result.attempts;
        }
        candidates.push_back(std::move(result));
      }
    }
    return out;
  }
  int points_per_cloud() const override { return 0; }
  bool wants_global_points() const override { return false; }
  bool global_points_in_patch_frame() const override { return false; }
  bool decode_swaps_xz() const override { return false; }
  int max_boundary_faces() const override { return 300; }
  int patch_faces() const override { return 200; }
  uint64_t sequence_bytes(int64_t) const override { return 0; }
  uint64_t condition_bytes() const override { return 0; }
  std::string description() const override { return "hand-made"; }

 private:
  DamagePlan plan_;
  size_t patches_ = 0;
};

GeneratorFactory hand_made(DamagePlan plan) {
  return [plan](const std::string&, const EngineOptions&) -> Result<std::unique_ptr<PatchGenerator>> {
    return std::unique_ptr<PatchGenerator>(std::make_unique<HandMadeGenerator>(plan));
  };
}

// A closed sphere of 1280 faces, patches of about 200.
RunOptions sphere_run(const TempDir& dir) {
  const Mesh sphere = test_shapes::icosphere(3);
  EXPECT_TRUE(write_mesh(dir.file("sphere.obj"), sphere).ok());
  RunOptions o;
  o.input_path = dir.file("sphere.obj");
  o.output_path = dir.file("out.obj");
  o.model_path = "hand-made";
  o.threads = 2;
  return o;
}

EdgeStats output_edges(const RunOptions& o) {
  auto out = read_mesh(o.output_path);
  EXPECT_TRUE(out.ok());
  return out.ok() ? edge_stats(*out) : EdgeStats{};
}

TEST(FitAndFallback, TheOracleFitsAndNothingFallsBack) {
  TempDir dir;
  RunOptions o = sphere_run(dir);
  o.fallback = Fallback::decimate;
  const auto r = run_meshmosaic(o, hand_made([](size_t, int) { return Damage::none; }));
  ASSERT_TRUE(r.ok()) << r.status().message();
  ASSERT_GT(r->patches.size(), 4u);
  for (const PatchReport& p : r->patches) {
    EXPECT_GT(p.fit.fit, 0.95) << "patch " << p.id;
    EXPECT_FALSE(p.poor);
    EXPECT_FALSE(p.fell_back);
  }
  EXPECT_GT(r->fit.fit, 0.98);
  EXPECT_TRUE(r->input_closed);
  EXPECT_FALSE(r->poor());
  EXPECT_STREQ(r->fit_words(), "good");
  EXPECT_EQ(r->fallback_patches, 0u);
  EXPECT_EQ(output_edges(o).boundary_edges, 0u);
}

TEST(FitAndFallback, APoorPatchIsReportedAndFallsBackToAClosedMesh) {
  TempDir dir;
  RunOptions o = sphere_run(dir);
  const auto plan = [](size_t patch, int) { return patch == 2 ? Damage::shrink : Damage::none; };
  const auto kept = run_meshmosaic(o, hand_made(plan));
  ASSERT_TRUE(kept.ok()) << kept.status().message();
  const PatchReport& bad = kept->patches[2];
  EXPECT_LT(bad.fit.fit, 0.3);
  EXPECT_TRUE(bad.poor);
  EXPECT_FALSE(bad.fell_back);
  EXPECT_EQ(bad.attempts, 1);  // no --min-fit: a poor patch is not resampled
  EXPECT_EQ(kept->poor_patches, 1u);
  EXPECT_TRUE(kept->poor());  // kept as generated
  EXPECT_STREQ(kept->fit_words(), "poor");
  EXPECT_GT(output_edges(o).boundary_edges, 0u);

  o.fallback = Fallback::decimate;
  const auto replaced = run_meshmosaic(o, hand_made(plan));
  ASSERT_TRUE(replaced.ok()) << replaced.status().message();
  for (size_t k = 0; k < replaced->patches.size(); ++k) {
    const PatchReport& p = replaced->patches[k];
    EXPECT_EQ(p.fell_back, k == 2) << "patch " << p.id;
    EXPECT_GT(p.output_faces, 0u);
  }
  EXPECT_EQ(replaced->poor_patches, 1u);
  EXPECT_EQ(replaced->fallback_patches, 1u);
  EXPECT_GE(replaced->zipped_seams, 1u);
  EXPECT_FALSE(replaced->poor());
  EXPECT_GT(replaced->fit.fit, 0.95);
  const EdgeStats edges = output_edges(o);
  EXPECT_EQ(edges.boundary_edges, 0u);
  EXPECT_EQ(edges.non_manifold_edges, 0u);
}

// A hole fits well enough, but leaves the closed input's output open: the patch falls back.
TEST(FitAndFallback, AnOpenSeamOnAClosedInputFallsBackToo) {
  TempDir dir;
  RunOptions o = sphere_run(dir);
  o.fallback = Fallback::decimate;
  const auto r = run_meshmosaic(o, hand_made([](size_t patch, int) { return patch == 1 ? Damage::hole : Damage::none; }));
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->poor_patches, 0u);
  EXPECT_GT(r->patches[1].fit.open_edges_inside, 0u);
  EXPECT_TRUE(r->patches[1].fell_back);
  EXPECT_LT(r->fallback_patches, r->patches.size());
  EXPECT_EQ(output_edges(o).boundary_edges, 0u);
  EXPECT_EQ(output_edges(o).non_manifold_edges, 0u);
}

TEST(FitAndFallback, EveryPatchPoorGivesTheClosedDecimatedInput) {
  TempDir dir;
  RunOptions o = sphere_run(dir);
  o.fallback = Fallback::decimate;
  const auto r = run_meshmosaic(o, hand_made([](size_t, int) { return Damage::shrink; }));
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->fallback_patches, r->patches.size());
  EXPECT_EQ(r->zipped_seams, 0u);
  EXPECT_FALSE(r->poor());
  EXPECT_GT(r->fit.fit, 0.95);
  EXPECT_LE(r->output_faces, r->input_faces);
  EXPECT_EQ(output_edges(o).boundary_edges, 0u);
  EXPECT_EQ(output_edges(o).non_manifold_edges, 0u);
}

// --min-fit resamples a poor attempt within --retries; without it the first attempt stays.
TEST(FitAndFallback, MinFitResamplesAPoorAttempt) {
  TempDir dir;
  RunOptions o = sphere_run(dir);
  o.retries = 2;
  const auto plan = [](size_t patch, int attempt) { return patch == 2 && attempt == 0 ? Damage::shrink : Damage::none; };
  const auto once = run_meshmosaic(o, hand_made(plan));
  ASSERT_TRUE(once.ok()) << once.status().message();
  EXPECT_TRUE(once->patches[2].poor);
  EXPECT_EQ(once->patches[2].attempts, 1);
  o.min_fit = 0.5;
  const auto again = run_meshmosaic(o, hand_made(plan));
  ASSERT_TRUE(again.ok()) << again.status().message();
  EXPECT_FALSE(again->patches[2].poor);
  EXPECT_EQ(again->patches[2].attempts, 2);
  EXPECT_GT(again->patches[2].fit.fit, 0.95);
  EXPECT_EQ(again->poor_patches, 0u);
  EXPECT_DOUBLE_EQ(again->min_fit, 0.5);
}

}  // namespace
}  // namespace mm
