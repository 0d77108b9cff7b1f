// Training samples: deterministic, decodable, causal (boundary only from earlier patches), bounded,
// and identical to what inference feeds the model.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <set>

#include "../mesh/test_util.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/pipeline/run.h"
#include "meshmosaic/pipeline/training.h"
#include "meshmosaic/tokenizer/tokenizer.h"

namespace mm {
namespace {

TrainingOptions small_options() {
  TrainingOptions o;
  o.patch_faces = 300;
  o.n_points = 128;
  return o;
}

Mesh load(const char* name) {
  auto m = read_mesh(testing_util::data_path(name));
  EXPECT_TRUE(m.ok()) << name;
  return m.ok() ? *m : Mesh{};
}

using Triple = std::array<GridCoord, 3>;

Triple sorted_triple(GridCoord a, GridCoord b, GridCoord c) {
  Triple t{a, b, c};
  std::sort(t.begin(), t.end());
  return t;
}

TEST(Training, SameSeedSameBytes) {
  testing_util::TempDir dir;
  TrainsetOptions o;
  o.inputs = {testing_util::data_path("boat.obj"), testing_util::data_path("teapot.obj")};
  o.draws = 2;
  o.seed = 5;
  o.training = small_options();
  o.out = dir.file("a.bin");
  auto a = write_trainset(o);
  ASSERT_TRUE(a.ok()) << a.status().message();
  o.out = dir.file("b.bin");
  ASSERT_TRUE(write_trainset(o).ok());
  o.seed = 6;
  o.out = dir.file("c.bin");
  ASSERT_TRUE(write_trainset(o).ok());
  const std::string bytes_a = testing_util::read_bytes(dir.file("a.bin"));
  EXPECT_EQ(bytes_a, testing_util::read_bytes(dir.file("b.bin")));
  EXPECT_NE(bytes_a, testing_util::read_bytes(dir.file("c.bin")));
  EXPECT_EQ(bytes_a.size(), a->bytes);
  ASSERT_GE(bytes_a.size(), 32u);
  EXPECT_EQ(std::memcmp(bytes_a.data(), "MMTRAIN\0", 8), 0);
  uint64_t samples = 0;
  std::memcpy(&samples, bytes_a.data() + 24, 8);
  EXPECT_EQ(samples, a->samples);
  EXPECT_GT(samples, 2u);
}

TEST(Training, TargetTokensDecodeBackToThePatch) {
  for (const char* name : {"spot.obj", "teapot.obj", "suzanne.obj"}) {
    auto draw = make_training_draw(load(name), 3, small_options());
    ASSERT_TRUE(draw.ok()) << draw.status().message();
    ASSERT_GT(draw->patches.size(), 1u) << name;
    for (const TrainingPatch& p : draw->patches) {
      // The patch's faces on the local grid, corners that merge dropped.
      std::set<Triple> expected;
      for (int32_t f : p.input_faces) {
        GridCoord k[3];
        for (int c = 0; c < 3; ++c) k[c] = discretize(p.to_local.apply(draw->mesh.vertices[draw->mesh.faces[f][c]]));
        if (k[0] == k[1] || k[1] == k[2] || k[0] == k[2]) continue;
        expected.insert(sorted_triple(k[0], k[1], k[2]));
      }
      DetokenizeOptions options;
      options.stream_terminated = true;
      const Detokenized decoded = detokenize(p.target_tokens, options);
      std::set<Triple> got;
      for (size_t f = 0; f < decoded.n_faces(); ++f)
        got.insert(sorted_triple(decoded.corners[3 * f], decoded.corners[3 * f + 1], decoded.corners[3 * f + 2]));
      EXPECT_EQ(got, expected) << name << " patch " << p.patch_id;
    }
  }
}

TEST(Training, BoundaryOnlyFromEarlierPatches) {
  for (const char* name : {"spot.obj", "bunny.obj", "suzanne.obj", "teapot.obj"}) {
    for (bool oracle_boundary : {false, true}) {
      SCOPED_TRACE(oracle_boundary ? "oracle boundary" : "input boundary");
      TrainingOptions o = small_options();
      o.max_boundary_faces = 40;
      o.oracle_boundary = oracle_boundary;
      auto draw = make_training_draw(load(name), 9, o);
      ASSERT_TRUE(draw.ok()) << draw.status().message();
      std::map<int32_t, int32_t> position;  // patch id -> BFS position
      for (size_t i = 0; i < draw->order.size(); ++i) position[draw->order[i]] = static_cast<int32_t>(i);
      size_t with_boundary = 0;
      for (const TrainingPatch& p : draw->patches) {
        EXPECT_EQ(position[p.patch_id], p.order_index);
        if (p.order_index == 0) {
          EXPECT_TRUE(p.boundary_faces.empty());
        }
        EXPECT_LE(p.boundary_faces.size(), 40u);
        EXPECT_EQ(p.boundary_faces.empty(), p.boundary_tokens.empty());
        ASSERT_EQ(p.boundary_patches.size(), p.boundary_faces.size());
        for (size_t i = 0; i < p.boundary_faces.size(); ++i) {
          EXPECT_LT(position[p.boundary_patches[i]], p.order_index) << name;
          if (!oracle_boundary) {
            EXPECT_EQ(p.boundary_patches[i], draw->labels[p.boundary_faces[i]]);
          }
        }
        with_boundary += !p.boundary_faces.empty();
      }
      // BFS order: every patch of a connected shape but the first touches an earlier one.
      EXPECT_GE(with_boundary + 3, draw->patches.size()) << name;
    }
  }
}

TEST(Training, PointCloudsAndLimits) {
  const Mesh spot = load("spot.obj");
  auto draw = make_training_draw(spot, 1, small_options());
  ASSERT_TRUE(draw.ok());
  for (const TrainingPatch& p : draw->patches) {
    EXPECT_EQ(p.local_points.size(), 128u * 6);
    EXPECT_EQ(p.global_points.size(), 128u * 6);
    // Local points lie in the patch's [-0.95, 0.95] frame (f16 rounding aside).
    for (float v : p.local_points) EXPECT_LE(std::abs(v), 1.0f);
  }
  TrainingOptions none = small_options();
  none.n_points = 0;
  auto bare = make_training_draw(spot, 1, none);
  ASSERT_TRUE(bare.ok());
  EXPECT_TRUE(bare->patches[0].local_points.empty());
  EXPECT_EQ(bare->patches[0].target_tokens, draw->patches[0].target_tokens);

  TrainingOptions bad = small_options();
  bad.patch_faces = 0;
  EXPECT_EQ(make_training_draw(spot, 1, bad).status().code(), ErrorCode::usage);
  bad = small_options();
  bad.n_points = kMaxTrainsetPoints + 1;
  EXPECT_EQ(make_training_draw(spot, 1, bad).status().code(), ErrorCode::usage);
  EXPECT_EQ(make_training_draw(Mesh{}, 1, small_options()).status().code(), ErrorCode::bad_input);

  testing_util::TempDir dir;
  TrainsetOptions t;
  t.inputs = {testing_util::data_path("boat.obj")};
  t.out = dir.file("x.bin");
  t.draws = 0;
  EXPECT_EQ(write_trainset(t).status().code(), ErrorCode::usage);
  t.draws = kMaxTrainsetDraws + 1;
  EXPECT_EQ(write_trainset(t).status().code(), ErrorCode::usage);
  t.draws = 1;
  t.inputs = {dir.file("missing.obj")};
  EXPECT_EQ(write_trainset(t).status().code(), ErrorCode::bad_input);
  EXPECT_TRUE(std::filesystem::is_empty(dir.file("")));  // neither the output nor its temporary
}

// Records what the pipeline hands the model and answers with the oracle's tokens.
class RecordingGenerator final : public PatchGenerator {
 public:
  RecordingGenerator(std::vector<PatchRequest>* log, std::vector<std::vector<Token>>* oracle_tokens)
      : log_(log), oracle_tokens_(oracle_tokens) {}
  Result<std::vector<std::vector<PatchResult>>> generate(std::span<const PatchRequest> requests, int) override {
    std::vector<std::vector<PatchResult>> out;
    for (const PatchRequest& request : requests) {
      MM_ASSIGN_OR_RETURN(Tokenization t, tokenize(*request.patch_local, TokenizeMode::in_frame));
      log_->push_back(request);
      log_->back().patch_local = nullptr;  // it lives only during the call
      PatchResult r;
      r.tokens = std::move(t.serialization.tokens);
      r.stop = StopReason::eos;
      if (request.accept) request.accept(0, r);
      oracle_tokens_->push_back(r.tokens);
      out.push_back({std::move(r)});
    }
    return out;
  }
  int points_per_cloud() const override { return 128; }
  bool wants_global_points() const override { return true; }
  bool global_points_in_patch_frame() const override { return false; }
  bool decode_swaps_xz() const override { return false; }
  int max_boundary_faces() const override { return 512; }
  int patch_faces() const override { return 2000; }
  uint64_t sequence_bytes(int64_t) const override { return 0; }
  uint64_t condition_bytes() const override { return 0; }
  std::string description() const override { return "recorder"; }

 private:
  std::vector<PatchRequest>* log_;
  std::vector<std::vector<Token>>* oracle_tokens_;
};

// Runs inference with a recording generator and makes the training draw of the same seed.
void expect_matches_inference(const char* segment, SegmentMode mode, bool oracle_boundary = false) {
  SCOPED_TRACE(std::string(segment) + (oracle_boundary ? ", oracle boundary" : ""));
  testing_util::TempDir dir;
  std::vector<PatchRequest> log;
  std::vector<std::vector<Token>> oracle_tokens;  // the tokens each call answered
  RunOptions o;
  o.input_path = testing_util::data_path("spot.obj");
  o.output_path = dir.file("out.obj");
  o.model_path = "recorder";
  o.segment = segment;
  o.patch_faces = 300;
  o.seed = 21;
  o.retries = 0;
  auto report = run_meshmosaic(o, [&](const std::string&, const EngineOptions&) -> Result<std::unique_ptr<PatchGenerator>> {
    return std::unique_ptr<PatchGenerator>(std::make_unique<RecordingGenerator>(&log, &oracle_tokens));
  });
  ASSERT_TRUE(report.ok()) << report.status().message();
  TrainingOptions training = small_options();
  training.segment = mode;
  training.oracle_boundary = oracle_boundary;
  auto draw = make_training_draw(load("spot.obj"), 21, training);
  ASSERT_TRUE(draw.ok());
  ASSERT_EQ(draw->patches.size(), log.size());
  ASSERT_EQ(report->patches.size(), log.size());
  for (size_t i = 0; i < log.size(); ++i) {
    const TrainingPatch& p = draw->patches[i];
    EXPECT_EQ(report->patches[i].id, p.patch_id);
    EXPECT_EQ(report->patches[i].input_faces, p.input_faces.size());
    // The global cloud is the same for every patch.
    EXPECT_EQ(log[i].global_points, p.global_points);
  }
  // The first patch has no boundary, so its frame, clouds and tokens match bit for bit. Later
  // patches see generated (here: requantized) faces instead of the input's, so frames differ
  // by up to a cell.
  EXPECT_TRUE(log[0].boundary_tokens.empty());
  EXPECT_EQ(log[0].local_points, draw->patches[0].local_points);
  EXPECT_EQ(oracle_tokens[0], draw->patches[0].target_tokens);
  if (!oracle_boundary) {
    // The input faces are not what inference conditions on: some later boundary differs.
    size_t differ = 0;
    for (size_t i = 1; i < log.size(); ++i) differ += log[i].boundary_tokens != draw->patches[i].boundary_tokens;
    EXPECT_GT(differ, 0u);
    return;
  }
  // With the oracle's assembly as boundary source, every patch sees what the oracle run saw.
  size_t with_boundary = 0;
  for (size_t i = 0; i < log.size(); ++i) {
    const TrainingPatch& p = draw->patches[i];
    EXPECT_EQ(log[i].boundary_tokens, p.boundary_tokens) << "patch " << i;
    EXPECT_EQ(log[i].local_points, p.local_points) << "patch " << i;
    EXPECT_EQ(oracle_tokens[i], p.target_tokens) << "patch " << i;
    EXPECT_EQ(report->patches[i].boundary_faces, p.boundary_faces.size()) << "patch " << i;
    with_boundary += !p.boundary_tokens.empty();
  }
  EXPECT_GT(with_boundary, log.size() / 2);
}

TEST(Training, MatchesWhatInferenceFeedsTheModel) {
  expect_matches_inference("random", SegmentMode::random);
  expect_matches_inference("random", SegmentMode::random, true);
  expect_matches_inference("auto", SegmentMode::automatic, true);
}

// The default inference segmentation: the same patches whatever the seed; only the clouds change.
TEST(Training, AutomaticSegmentationAsInference) {
  TrainingOptions o = small_options();
  o.segment = SegmentMode::automatic;
  auto a = make_training_draw(load("spot.obj"), 1, o);
  auto b = make_training_draw(load("spot.obj"), 2, o);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->labels, b->labels);
  ASSERT_EQ(a->patches.size(), b->patches.size());
  for (size_t i = 0; i < a->patches.size(); ++i) EXPECT_EQ(a->patches[i].target_tokens, b->patches[i].target_tokens);
  EXPECT_NE(a->patches[0].local_points, b->patches[0].local_points);
  o.segment = SegmentMode::labels;
  auto labels = make_training_draw(load("spot.obj"), 1, o);
  ASSERT_FALSE(labels.ok());
  EXPECT_EQ(labels.status().code(), ErrorCode::usage);
}

}  // namespace
}  // namespace mm
