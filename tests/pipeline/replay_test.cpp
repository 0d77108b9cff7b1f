// run_replay on tiny random models: the oracle's tokens per patch, the model's work on every one of
// them (one step per token, as the session counts), the oracle run's mesh, stages that partition
// the wall time, and the errors of a bad mesh, model or option.
#include <gtest/gtest.h>

#include <filesystem>

#include <nlohmann/json.hpp>

#include "../mesh/test_util.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/pipeline/replay.h"
#include "meshmosaic/pipeline/segment.h"
#include "meshmosaic/weights/writer.h"

namespace mm {
namespace {

using testing_util::TempDir;

std::string tiny_model(const TempDir& dir, const std::string& extensions = "", DType dtype = DType::f32,
                       bool swap_xz = false) {
  auto config = preset_config("tiny");
  EXPECT_TRUE(config.ok());
  if (!extensions.empty()) {
    EXPECT_TRUE(enable_extensions(*config, extensions).ok());
  }
  config->vocab.decode_swap_xz = swap_xz;
  const std::string path = dir.file("tiny" + extensions + dtype_name(dtype) + (swap_xz ? "swap" : "") + ".mmw");
  EXPECT_TRUE(write_random_weights(path, *config, RandomInit{1}, dtype, "{}").ok());
  return path;
}

ReplayOptions replay_options(const std::string& mesh, const std::string& model) {
  ReplayOptions o;
  o.input_path = testing_util::data_path(mesh);
  o.model_path = model;
  o.threads = 1;  // a model this small runs slower on more threads
  return o;
}

Result<RunReport> oracle_run(const ReplayOptions& replay, int patch_faces, const std::string& output) {
  RunOptions o;
  o.input_path = replay.input_path;
  o.output_path = output;
  o.oracle = true;
  o.patch_faces = patch_faces;
  o.max_patch_tokens = replay.max_patch_tokens;
  o.retries = 0;
  return run_meshmosaic(o);
}

// The stages of a replay, summed; each one is checked not to be negative (beyond rounding).
double stage_sum(const ReplayReport& r) {
  const double stages[] = {r.load_seconds,     r.segment_seconds, r.prepare_seconds, r.encoder_seconds,
                           r.prefill_seconds,  r.decode_seconds,  r.oracle_seconds,  r.generate_other_seconds,
                           r.assemble_seconds, r.write_seconds,   r.other_seconds};
  double sum = 0;
  for (double s : stages) {
    EXPECT_GE(s, -1e-9);
    sum += s;
  }
  return sum;
}

// The replay's tokens, boundaries and mesh are the oracle run's, with every model extension off and on.
TEST(Replay, TokensAndMeshAreTheOracleRunsAndEveryTokenIsStepped) {
  TempDir dir;
  for (const char* flags : {"", "gru,global,prefix"}) {
    const std::string extensions = flags;
    ReplayOptions o = replay_options("boat.obj", tiny_model(dir, extensions));
    o.output_path = dir.file("replay.ply");
    auto r = run_replay(o);
    ASSERT_TRUE(r.ok()) << extensions << ": " << r.status().message();
    EXPECT_EQ(r->patch_faces, patch_faces_for_window(90));  // the tiny model's window: 20 faces
    auto oracle = oracle_run(o, r->patch_faces, dir.file("oracle.ply"));
    ASSERT_TRUE(oracle.ok()) << oracle.status().message();

    ASSERT_GE(r->patches.size(), 4u) << extensions;
    ASSERT_EQ(r->patches.size(), oracle->patches.size());
    ASSERT_EQ(r->run.patches.size(), r->patches.size());
    int64_t generated = 0, steps = 0, prompts = 0;
    size_t with_boundary = 0;
    for (size_t i = 0; i < r->patches.size(); ++i) {
      const ReplayPatch& p = r->patches[i];
      const PatchReport& q = oracle->patches[i];
      EXPECT_EQ(p.id, q.id) << i;
      EXPECT_EQ(r->run.patches[i].boundary_faces, q.boundary_faces) << i;
      EXPECT_EQ(size_t(p.generated_tokens), q.generated_tokens) << i;
      EXPECT_EQ(r->run.patches[i].generated_tokens, q.generated_tokens) << i;
      EXPECT_EQ(r->run.patches[i].output_faces, q.output_faces) << i;
      EXPECT_EQ(r->run.patches[i].stop_reason, "eos") << i;
      EXPECT_GT(p.generated_tokens, 0) << i;
      // Ended by EOS: every generated token went through Session::step.
      EXPECT_EQ(p.decode_steps, p.generated_tokens) << i;
      // The prompt is [BOS], or with the boundary prefix the boundary's tokens then BOS.
      if (extensions.empty()) {
        EXPECT_EQ(p.prompt_tokens, 1) << i;
      } else {
        EXPECT_EQ(p.prompt_tokens > 1, q.boundary_faces > 0) << i;
      }
      EXPECT_EQ(r->run.patches[i].prompt_tokens, p.prompt_tokens) << i;
      with_boundary += q.boundary_faces > 0;
      generated += p.generated_tokens;
      steps += p.decode_steps;
      prompts += p.prompt_tokens;
    }
    EXPECT_GE(with_boundary, 1u);
    EXPECT_EQ(r->generated_tokens, generated);
    EXPECT_EQ(r->decode_steps, steps);
    EXPECT_EQ(r->decode_steps, r->generated_tokens);
    EXPECT_EQ(r->prompt_tokens, prompts);

    // The same mesh, byte for byte.
    EXPECT_EQ(testing_util::read_bytes(o.output_path), testing_util::read_bytes(dir.file("oracle.ply")));
    auto a = read_mesh(o.output_path);
    auto b = read_mesh(dir.file("oracle.ply"));
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_EQ(a->n_faces(), b->n_faces());
    EXPECT_EQ(a->n_vertices(), b->n_vertices());
    EXPECT_EQ(a->faces, b->faces);
    EXPECT_EQ(r->run.output_faces, oracle->output_faces);
    EXPECT_EQ(r->run.output_vertices, oracle->output_vertices);
    EXPECT_EQ(r->run.output_faces, 156u);  // boat is closed: the oracle gives back every face

    EXPECT_EQ(r->dtypes.size(), 1u);
    EXPECT_EQ(r->dtypes[0].dtype, "f32");
    EXPECT_GT(r->dtypes[0].tensors, 0);
    EXPECT_EQ(r->threads, 1);
    EXPECT_FALSE(r->isa.empty());
    EXPECT_GT(r->peak_rss_bytes, 0);
  }
}

// A patch cut by the budget ends after its last draw, without stepping it (as the engine's loop).
TEST(Replay, BudgetCutPatchesStepAllButTheirLastToken) {
  TempDir dir;
  ReplayOptions o = replay_options("boat.obj", tiny_model(dir));
  o.max_patch_tokens = 40;
  o.output_path = dir.file("replay.obj");
  auto r = run_replay(o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  auto oracle = oracle_run(o, r->patch_faces, dir.file("oracle.obj"));
  ASSERT_TRUE(oracle.ok()) << oracle.status().message();
  ASSERT_EQ(r->patches.size(), oracle->patches.size());
  size_t cut = 0;
  for (size_t i = 0; i < r->patches.size(); ++i) {
    const ReplayPatch& p = r->patches[i];
    EXPECT_EQ(size_t(p.generated_tokens), oracle->patches[i].generated_tokens) << i;
    EXPECT_LE(p.generated_tokens, 40) << i;
    if (r->run.patches[i].stop_reason == "budget") {
      ++cut;
      EXPECT_EQ(p.generated_tokens, 40) << i;
      EXPECT_EQ(p.decode_steps, p.generated_tokens - 1) << i;
    } else {
      EXPECT_EQ(p.decode_steps, p.generated_tokens) << i;
    }
  }
  EXPECT_GE(cut, 1u);
  EXPECT_EQ(r->decode_steps, r->generated_tokens - int64_t(cut));
  EXPECT_EQ(testing_util::read_bytes(o.output_path), testing_util::read_bytes(dir.file("oracle.obj")));
}

// The oracle's tokens are the tokenizer's: they decode without the x/z swap whatever the model's
// config says about its own output.
TEST(Replay, DecodesAsTheOracleWhateverTheModelsConvention) {
  TempDir dir;
  ReplayOptions o = replay_options("boat.obj", tiny_model(dir, "", DType::f32, true));
  o.output_path = dir.file("replay.obj");
  auto r = run_replay(o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  ASSERT_TRUE(oracle_run(o, r->patch_faces, dir.file("oracle.obj")).ok());
  EXPECT_EQ(testing_util::read_bytes(o.output_path), testing_util::read_bytes(dir.file("oracle.obj")));
}

TEST(Replay, StagesPartitionTheWallTime) {
  TempDir dir;
  ReplayOptions o = replay_options("spot.obj", tiny_model(dir, "global"));
  o.patch_faces = 600;
  o.json_path = dir.file("replay.json");
  auto r = run_replay(o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_FALSE(std::filesystem::exists(dir.file("replay.ply")));  // no output asked for, none written
  EXPECT_NEAR(stage_sum(*r), r->total_seconds, 1e-9 * r->total_seconds);
  EXPECT_GE(r->load_seconds, r->model_load_seconds);
  // What no stage covers is small (a generous bound: the shared machine may preempt anywhere).
  EXPECT_LE(r->other_seconds, 0.05 * r->total_seconds + 0.05);
  EXPECT_GT(r->decode_seconds, 0.0);
  EXPECT_GT(r->faces_per_minute(), 0.0);
  EXPECT_GT(r->cpu_share, 0.0);

  // The JSON file: the same figures.
  const nlohmann::json j = nlohmann::json::parse(testing_util::read_bytes(o.json_path));
  double json_sum = 0;
  for (const auto& [name, seconds] : j["seconds"].items()) {
    if (name != "total") json_sum += seconds.get<double>();
  }
  EXPECT_NEAR(json_sum, j["seconds"]["total"].get<double>(), 1e-9 * r->total_seconds);
  EXPECT_EQ(j["tokens"]["generated"].get<int64_t>(), r->generated_tokens);
  EXPECT_EQ(j["tokens"]["decode_steps"].get<int64_t>(), r->decode_steps);
  EXPECT_EQ(j["per_patch"].size(), r->run.patches_total);
  EXPECT_EQ(j["output_faces"].get<size_t>(), r->run.output_faces);
  EXPECT_EQ(j["patch_faces"].get<int>(), 600);
  EXPECT_EQ(j["dtypes"]["f32"]["tensors"].get<int64_t>(), r->dtypes[0].tensors);
  const std::string table = r->to_table();
  for (const char* what : {"encoder", "prefill", "decoding", "assembly", "other", "total", "peak RSS"})
    EXPECT_NE(table.find(what), std::string::npos) << what;
}

// Patches generated together and candidates: the same mesh as one patch at a time, every
// candidate replaying the patch's tokens (n candidates cost n times the tokens and steps).
TEST(Replay, ParallelPatchesAndCandidates) {
  TempDir dir;
  ReplayOptions o = replay_options("teapot.obj", tiny_model(dir, "gru,prefix"));
  o.parallel_patches = 1;
  o.output_path = dir.file("one.ply");
  auto one = run_replay(o);
  ASSERT_TRUE(one.ok()) << one.status().message();
  o.parallel_patches = 6;
  o.candidates = 3;
  o.output_path = dir.file("batched.ply");
  auto batched = run_replay(o);
  ASSERT_TRUE(batched.ok()) << batched.status().message();
  EXPECT_EQ(testing_util::read_bytes(dir.file("one.ply")), testing_util::read_bytes(dir.file("batched.ply")));
  ASSERT_EQ(batched->patches.size(), one->patches.size());
  for (size_t i = 0; i < one->patches.size(); ++i) {
    EXPECT_EQ(batched->patches[i].candidates, 3);
    EXPECT_EQ(batched->patches[i].generated_tokens, 3 * one->patches[i].generated_tokens);
    EXPECT_EQ(batched->patches[i].decode_steps, 3 * one->patches[i].decode_steps);
  }
  EXPECT_EQ(batched->run.parallel_patches, 6);
  EXPECT_GT(batched->run.waves, 1u);
  EXPECT_NEAR(stage_sum(*batched), batched->total_seconds, 1e-6 * batched->total_seconds + 1e-9);
}

TEST(Replay, DtypesOfTheFile) {
  TempDir dir;
  auto r = run_replay(replay_options("boat.obj", tiny_model(dir, "", DType::bf16)));
  ASSERT_TRUE(r.ok()) << r.status().message();
  int64_t bf16 = 0, f32 = 0;
  uint64_t bytes = 0;
  for (const DTypeCount& d : r->dtypes) {
    if (d.dtype == "bf16") bf16 = d.tensors;
    if (d.dtype == "f32") f32 = d.tensors;  // 1-D tensors stay f32
    bytes += d.bytes;
  }
  EXPECT_GT(bf16, 0);
  EXPECT_GT(f32, 0);
  EXPECT_LE(bytes, r->model_file_bytes);
}

TEST(Replay, BadMeshModelOrOptions) {
  TempDir dir;
  const std::string model = tiny_model(dir);
  auto code_of = [](const ReplayOptions& o) {
    auto r = run_replay(o);
    return r.ok() ? ErrorCode::ok : r.status().code();
  };
  auto message_of = [](const ReplayOptions& o) {
    auto r = run_replay(o);
    return r.ok() ? std::string() : r.status().message();
  };
  ReplayOptions o = replay_options("boat.obj", model);

  o.input_path = dir.file("missing.obj");
  EXPECT_EQ(code_of(o), ErrorCode::bad_input);
  EXPECT_NE(message_of(o).find("missing.obj"), std::string::npos);
  testing_util::write_bytes(dir.file("points.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\n");
  o.input_path = dir.file("points.obj");
  EXPECT_EQ(code_of(o), ErrorCode::bad_input);
  testing_util::write_bytes(dir.file("flat.obj"), "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n");  // zero area only
  o.input_path = dir.file("flat.obj");
  EXPECT_EQ(code_of(o), ErrorCode::bad_input);
  testing_util::write_bytes(dir.file("bad.obj"), "v 0 0 zero\nf 1 2 3\n");
  o.input_path = dir.file("bad.obj");
  EXPECT_EQ(code_of(o), ErrorCode::bad_input);

  o = replay_options("boat.obj", dir.file("missing.mmw"));
  EXPECT_EQ(code_of(o), ErrorCode::model);
  EXPECT_NE(message_of(o).find("missing.mmw"), std::string::npos);
  const std::string bytes = testing_util::read_bytes(model);
  testing_util::write_bytes(dir.file("truncated.mmw"), bytes.substr(0, bytes.size() / 2));
  o.model_path = dir.file("truncated.mmw");
  EXPECT_EQ(code_of(o), ErrorCode::model);

  o = replay_options("boat.obj", "");
  EXPECT_EQ(code_of(o), ErrorCode::usage);
  o = replay_options("boat.obj", model);
  o.patch_faces = -1;
  EXPECT_EQ(code_of(o), ErrorCode::usage);
  o = replay_options("boat.obj", model);
  o.json_path = dir.file("no/such/dir/r.json");
  EXPECT_EQ(code_of(o), ErrorCode::bad_input);
}

// The run_meshmosaic option the replay uses: every stage, no file.
TEST(Pipeline, RunsWithoutWritingWhenAsked) {
  RunOptions o;
  o.input_path = testing_util::data_path("boat.obj");
  o.oracle = true;
  EXPECT_EQ(run_meshmosaic(o).status().code(), ErrorCode::usage);  // writing is the default: a path is needed
  o.write_output = false;
  auto r = run_meshmosaic(o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->output_faces, 156u);
  EXPECT_EQ(r->write_seconds, 0.0);
}

}  // namespace
}  // namespace mm
