// Batched runs (docs/pipeline.md, "Patches in parallel" and "Best of N"): the schedule's rules,
// the output independent of how many patches decode together, candidates scored and the best
// kept, and the up-front memory check.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <set>

#include "../mesh/test_util.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/model/session.h"
#include "meshmosaic/mesh/preprocess.h"
#include "meshmosaic/pipeline/boundary.h"
#include "meshmosaic/pipeline/model_generator.h"
#include "meshmosaic/pipeline/run.h"
#include "meshmosaic/pipeline/schedule.h"
#include "meshmosaic/pipeline/segment.h"
#include "meshmosaic/pipeline/training.h"
#include "meshmosaic/weights/writer.h"

namespace mm {
namespace {

using testing_util::TempDir;

std::string tiny_model(const TempDir& dir) {
  auto config = preset_config("tiny");
  EXPECT_TRUE(config.ok());
  const std::string path = dir.file("tiny.mmw");
  EXPECT_TRUE(write_random_weights(path, *config, RandomInit{7}, DType::f32, "{}").ok());
  return path;
}

// The tiny random model on a small mesh: it samples garbage, some of which decodes to faces.
RunOptions model_run(const std::string& model, const std::string& out) {
  RunOptions o;
  o.input_path = testing_util::data_path("teapot.obj");
  o.output_path = out;
  o.model_path = model;
  o.patch_faces = 60;
  o.max_patch_tokens = 90;
  o.temperature = 0.8f;
  o.seed = 3;
  o.retries = 1;
  o.threads = 2;
  return o;
}

Mesh shape_of(const char* name) {
  auto mesh = read_mesh(testing_util::data_path(name));
  EXPECT_TRUE(mesh.ok());
  clean_mesh(*mesh);
  apply_transform(*mesh, normalization_transform(bounding_box(*mesh), 0.95));
  return *mesh;
}

Mesh faces_of(const Mesh& mesh, const std::vector<int32_t>& faces) {
  Mesh out;
  out.vertices = mesh.vertices;
  for (int32_t f : faces) out.faces.push_back(mesh.faces[f]);
  return out;
}

// Parents are exactly the earlier patches with a face within the margin (checked against the
// boundary selection on each earlier patch alone), touching ones among them; waves follow them,
// and no two patches of a wave touch.
TEST(Schedule, ParentsAreTheEarlierPatchesWithinTheMarginAndWavesFollowThem) {
  for (const double margin_fraction : {0.0, 0.02, 0.1}) {
    const Mesh mesh = shape_of("teapot.obj");
    SegmentOptions segment;
    segment.patch_faces = 60;
    auto segmentation = segment_mesh(mesh, segment);
    ASSERT_TRUE(segmentation.ok()) << segmentation.status().message();
    const std::vector<PatchInfo> patches = describe_patches(mesh, segmentation->labels, segmentation->n_patches);
    const std::vector<int32_t> order = bfs_patch_order(patches, 1);
    const double margin = margin_fraction * bounding_box(mesh).diagonal();
    const PatchSchedule s = schedule_patches(mesh, patches, order, margin);
    ASSERT_GT(patches.size(), 10u);
    ASSERT_EQ(s.parents.size(), patches.size());
    size_t position = 0, widest = 0, parents_seen = 0;
    std::vector<size_t> position_of(patches.size());
    for (int32_t p : order) position_of[p] = position++;
    for (int32_t p : order) {
      const std::vector<int32_t>& parents = s.parents[p];
      EXPECT_TRUE(std::is_sorted(parents.begin(), parents.end()));
      int32_t wave = 0;
      for (int32_t q : order) {
        if (position_of[q] >= position_of[p]) break;
        const bool near = !select_boundary_faces(faces_of(mesh, patches[q].faces), mesh, patches[p].faces,
                                                 BoundaryOptions{1, margin})
                               .empty();
        const bool parent = std::binary_search(parents.begin(), parents.end(), q);
        EXPECT_EQ(parent, near) << "patch " << p << ", earlier patch " << q << ", margin " << margin;
        if (std::binary_search(patches[p].touching.begin(), patches[p].touching.end(), q)) {
          EXPECT_TRUE(parent);
        }
        if (parent) wave = std::max(wave, s.wave[q] + 1);
      }
      EXPECT_EQ(s.wave[p], wave) << "patch " << p;
      parents_seen += parents.size();
    }
    size_t listed = 0;
    for (const std::vector<int32_t>& w : s.waves) {
      widest = std::max(widest, w.size());
      listed += w.size();
      for (size_t i = 0; i < w.size(); ++i) {
        if (i > 0) {
          EXPECT_LT(position_of[w[i - 1]], position_of[w[i]]);  // the order's sequence
        }
        for (size_t j = 0; j < i; ++j)
          EXPECT_FALSE(std::binary_search(patches[w[i]].touching.begin(), patches[w[i]].touching.end(), w[j]));
      }
    }
    EXPECT_EQ(listed, patches.size());
    EXPECT_EQ(s.sequence().size(), patches.size());
    EXPECT_GT(widest, 1u) << "some patches can run together";
    EXPECT_GT(s.waves.size(), 1u);
    EXPECT_GT(parents_seen, patches.size() / 2);
  }
}

// Training samples see what inference sees: boundary faces only from the patch's parents.
TEST(Schedule, TrainingBoundariesComeFromParents) {
  TrainingOptions o;
  o.patch_faces = 300;
  o.n_points = 0;
  for (const bool oracle_boundary : {false, true}) {
    o.oracle_boundary = oracle_boundary;
    auto draw = make_training_draw(*read_mesh(testing_util::data_path("spot.obj")), 5, o);
    ASSERT_TRUE(draw.ok());
    const std::vector<PatchInfo> patches =
        describe_patches(draw->mesh, draw->labels, int32_t(*std::max_element(draw->labels.begin(), draw->labels.end()) + 1));
    const PatchSchedule s = schedule_patches(draw->mesh, patches, bfs_patch_order(patches, o.up_axis),
                                             o.boundary_margin * bounding_box(draw->mesh).diagonal());
    EXPECT_EQ(draw->order, s.sequence());
    size_t with_boundary = 0;
    for (const TrainingPatch& p : draw->patches) {
      const std::vector<int32_t>& parents = s.parents[p.patch_id];
      for (int32_t q : p.boundary_patches) EXPECT_TRUE(std::binary_search(parents.begin(), parents.end(), q));
      with_boundary += !p.boundary_patches.empty();
    }
    EXPECT_GT(with_boundary, draw->patches.size() / 2);
  }
}

// The same bytes whatever the number of patches decoding together: the oracle, and the random
// model with one and with several candidates (so retries and scores are exercised too).
TEST(BatchRun, OutputDoesNotDependOnParallelPatches) {
  TempDir dir;
  {
    RunOptions o;
    o.input_path = testing_util::data_path("teapot.obj");
    o.oracle = true;
    o.patch_faces = 60;
    std::string first;
    for (int n : {1, 3, 8}) {
      o.parallel_patches = n;
      o.output_path = dir.file("oracle" + std::to_string(n) + ".obj");
      auto r = run_meshmosaic(o);
      ASSERT_TRUE(r.ok()) << r.status().message();
      EXPECT_GT(r->waves, 1u);
      EXPECT_LT(r->waves, r->patches_total);
      const std::string bytes = testing_util::read_bytes(o.output_path);
      if (first.empty()) first = bytes;
      EXPECT_EQ(bytes, first) << "oracle, " << n << " patches at once";
    }
  }
  // The teapot in small patches, a few at a time.
  const std::string model = tiny_model(dir);
  for (int candidates : {1, 2}) {
    std::string first;
    size_t retried = 0;
    for (int n : {1, 8}) {
      RunOptions o = model_run(model, dir.file("model" + std::to_string(candidates) + "_" + std::to_string(n) + ".obj"));
      o.input_path = testing_util::data_path("teapot.obj");
      o.patch_faces = 30;
      o.max_patch_tokens = 40;
      o.candidates = candidates;
      o.parallel_patches = n;
      auto r = run_meshmosaic(o, model_generator_factory());
      ASSERT_TRUE(r.ok()) << r.status().message();
      const std::string bytes = testing_util::read_bytes(o.output_path);
      if (first.empty()) first = bytes;
      EXPECT_EQ(bytes, first) << candidates << " candidates, " << n << " patches at once";
      for (const PatchReport& p : r->patches) retried += p.attempts > 1;
    }
    EXPECT_GT(retried, 0u) << "the runs retry some patches";
  }
}

// Every candidate is listed and scored, the kept one fits best (the first on ties), the patch's
// fit is its kept candidate's, and the first candidate of a patch without parents is what a run of one candidate generates.
TEST(BatchRun, CandidatesAreScoredAndTheBestKept) {
  TempDir dir;
  const std::string model = tiny_model(dir);
  RunOptions o = model_run(model, dir.file("one.obj"));
  auto one = run_meshmosaic(o, model_generator_factory());
  ASSERT_TRUE(one.ok()) << one.status().message();
  o.candidates = 3;
  o.output_path = dir.file("three.obj");
  auto three = run_meshmosaic(o, model_generator_factory());
  ASSERT_TRUE(three.ok()) << three.status().message();
  ASSERT_EQ(three->patches.size(), one->patches.size());
  size_t not_first = 0, compared = 0;
  for (size_t i = 0; i < three->patches.size(); ++i) {
    const PatchReport& p = three->patches[i];
    ASSERT_EQ(p.candidates.size(), 3u);
    size_t best = 0;
    for (size_t c = 0; c < p.candidates.size(); ++c) {
      EXPECT_GE(p.candidates[c].fit.fit, 0.0);
      EXPECT_LE(p.candidates[c].fit.fit, 1.0);
      if (better_fit(p.candidates[c].fit, p.candidates[best].fit)) best = c;
    }
    EXPECT_EQ(p.chosen, best) << "patch " << p.id;
    EXPECT_EQ(p.fit.fit, p.candidates[best].fit.fit);
    EXPECT_EQ(p.fit.score, p.candidates[best].fit.score);
    EXPECT_EQ(p.generated_tokens, p.candidates[p.chosen].generated_tokens);
    not_first += p.chosen != 0;
    // The same patch of the one-candidate run (both runs list the patches in the same sequence).
    const PatchReport& alone = one->patches[i];
    ASSERT_EQ(alone.id, p.id);
    ASSERT_EQ(alone.candidates.size(), 1u);
    EXPECT_EQ(alone.fit.score, alone.candidates[0].fit.score);
    if (p.parents.empty()) {
      EXPECT_EQ(p.candidates[0].generated_tokens, alone.generated_tokens) << "patch " << p.id;
      EXPECT_EQ(p.candidates[0].stop_reason, alone.stop_reason);
      ++compared;
    }
  }
  EXPECT_GT(not_first, 0u);
  EXPECT_GT(compared, 0u);
  EXPECT_GT(three->generated_tokens, 2 * one->generated_tokens);
}

// Too little memory for the batch: a usage error before any work, naming the options.
TEST(BatchRun, MemoryForTheBatchIsCheckedUpFront) {
  TempDir dir;
  const std::string model = tiny_model(dir);
  RunOptions o = model_run(model, dir.file("out.obj"));
  o.candidates = 4;
  o.parallel_patches = 8;
  o.memory_limit_bytes = 1 << 20;
  auto r = run_meshmosaic(o, model_generator_factory());
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), ErrorCode::usage);
  EXPECT_NE(r.status().message().find("--parallel-patches 8 with --candidates 4"), std::string::npos)
      << r.status().message();
  EXPECT_FALSE(std::filesystem::exists(o.output_path));
  o.memory_limit_bytes = int64_t(1) << 34;
  o.max_faces = 1;
  auto fits = run_meshmosaic(o, model_generator_factory());
  ASSERT_TRUE(fits.ok()) << fits.status().message();
  EXPECT_EQ(fits->parallel_patches, 8);

  // Automatic: the default, lowered to what fits (here: room for exactly three patches).
  auto loaded = load_pipeline_model(model, DType::f32);
  ASSERT_TRUE(loaded.ok());
  const ModelConfig& config = loaded->model.config();
  const uint64_t sequence = session_bytes(loaded->model, DType::f32, o.max_patch_tokens + 1 + 9 * config.extensions.max_boundary_faces);
  const uint64_t condition = condition_kv_bytes(loaded->model, config.context_tokens());
  o.parallel_patches = 0;
  o.memory_limit_bytes = int64_t(sequence * 4 * 3 + condition * 4);
  auto automatic = run_meshmosaic(o, model_generator_factory());
  ASSERT_TRUE(automatic.ok()) << automatic.status().message();
  EXPECT_EQ(automatic->parallel_patches, 3);
  o.candidates = 16;
  o.memory_limit_bytes = int64_t(1) << 34;
  automatic = run_meshmosaic(o, model_generator_factory());
  ASSERT_TRUE(automatic.ok()) << automatic.status().message();
  EXPECT_EQ(automatic->parallel_patches, 4);  // 64 sequences at most
}

}  // namespace
}  // namespace mm
