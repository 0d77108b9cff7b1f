// The oracle self-test: every stage but the network, on every test mesh and segmentation mode.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <set>

#include <nlohmann/json.hpp>

#include "../mesh/test_util.h"
#include "meshmosaic/eval/evaluate.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/mesh/preprocess.h"
#include "meshmosaic/pipeline/run.h"

namespace mm {
namespace {

struct MeshCase {
  const char* name;
  bool closed;
};

const MeshCase kMeshes[] = {{"spot.obj", true},     {"spot_quads.obj", true}, {"bunny.obj", true},
                            {"boat.obj", true},     {"teapot.obj", false},    {"suzanne.obj", false}};

TEST(Oracle, GivesBackTheInputWithClosedSeams) {
  testing_util::TempDir dir;
  for (const MeshCase& mc : kMeshes) {
    auto input = read_mesh(testing_util::data_path(mc.name));
    ASSERT_TRUE(input.ok());
    const EdgeStats input_edges = edge_stats(*input);
    const BoundingBox box = bounding_box(*input);
    // A vertex moves by at most half a cell diagonal when quantized and as much again by the glue
    // translation; patch cells are never larger than the whole shape's.
    const double cell = 2.0 / 512 * box.extent().maxCoeff() / 1.9;
    const double bound = std::sqrt(3.0) * cell;
    for (const char* segment : {"auto", "random", "components", "none"}) {
      RunOptions o;
      o.input_path = testing_util::data_path(mc.name);
      o.output_path = dir.file("out.ply");
      o.oracle = true;
      o.segment = segment;
      o.patch_faces = 400;
      o.seed = 11;
      const std::string what = std::string(mc.name) + " --segment " + segment;
      auto report = run_meshmosaic(o);
      ASSERT_TRUE(report.ok()) << what << ": " << report.status().message();
      auto out = read_mesh(o.output_path);
      ASSERT_TRUE(out.ok()) << what;
      EXPECT_EQ(testing_util::count_duplicate_faces(*out), 0u) << what;
      const EdgeStats edges = edge_stats(*out);
      EXPECT_EQ(edges.non_manifold_edges, 0u) << what;
      if (mc.closed) {
        EXPECT_EQ(edges.boundary_edges, 0u) << what;
        EXPECT_EQ(out->n_faces(), input->n_faces()) << what;  // no face collapses at these sizes
        EXPECT_EQ(out->n_vertices(), input->n_vertices()) << what;
      } else {
        // Open inputs: seams where one patch merged two of its input vertices into one cell while
        // its neighbour kept both can stay open (docs/pipeline.md); bounded here.
        EXPECT_LE(edges.boundary_edges, input_edges.boundary_edges + input->n_faces() / 100) << what;
        EXPECT_LE(out->n_faces(), input->n_faces()) << what;
        EXPECT_GE(out->n_faces(), input->n_faces() * 99 / 100) << what;
      }
      // Every output vertex is the requantized copy of an input vertex.
      double worst = 0;
      for (const Vec3& v : out->vertices) {
        double best = 1e300;
        for (const Vec3& w : input->vertices) best = std::min(best, (v - w).squaredNorm());
        worst = std::max(worst, std::sqrt(best));
      }
      EXPECT_LE(worst, bound) << what;
      EXPECT_EQ(report->patches_generated, report->patches_total) << what;
      if (std::string(segment) == "none") {
        EXPECT_EQ(report->patches_total, 1u);
      }
    }
  }
}

// The paper's metrics of the oracle output against its input, in the input's frame (placement
// errors count), next to the sampling noise floor: the input against itself with independent
// samples. Requantization moves points by about a cell (1/512 of the shape), well below the
// sample spacing, so the output must score about as well as a copy of the input. A misplaced or
// missing patch would not.
TEST(Oracle, MetricsAgainstTheInputAreThoseOfACopy) {
  testing_util::TempDir dir;
  for (const MeshCase& mc : kMeshes) {
    RunOptions o;
    o.input_path = testing_util::data_path(mc.name);
    o.output_path = dir.file("out.obj");
    o.oracle = true;
    o.patch_faces = 400;
    ASSERT_TRUE(run_meshmosaic(o).ok()) << mc.name;
    EvalOptions eval;
    eval.samples = 20000;
    eval.frame = NormalizationFrame::reference;
    eval.independent_samples = true;
    auto floor = evaluate_files(o.input_path, o.input_path, eval);
    auto got = evaluate_files(o.input_path, o.output_path, eval);
    ASSERT_TRUE(floor.ok() && got.ok()) << mc.name;
    const PointSetMetrics& f = floor->points;
    const PointSetMetrics& g = got->points;
    EXPECT_LT(g.cd_l1, 1.1 * f.cd_l1) << mc.name << ": floor " << f.cd_l1;
    EXPECT_GT(g.f1, 0.9 * f.f1) << mc.name << ": floor " << f.f1;
    EXPECT_GT(g.nc, f.nc - 0.01) << mc.name << ": floor " << f.nc;
    EXPECT_LT(g.hd, 1.5 * f.hd) << mc.name << ": floor " << f.hd;
    EXPECT_EQ(got->gen.watertight, got->ref.watertight) << mc.name;
  }
}

TEST(Oracle, ReportDumpColoursAndFaceBudget) {
  testing_util::TempDir dir;
  RunOptions o;
  o.input_path = testing_util::data_path("bunny.obj");
  o.output_path = dir.file("bunny.ply");
  o.oracle = true;
  o.patch_faces = 500;
  o.report_path = dir.file("report.json");
  o.dump_dir = dir.file("patches");
  o.color_patches = true;
  auto report = run_meshmosaic(o);
  ASSERT_TRUE(report.ok()) << report.status().message();
  std::ifstream in(o.report_path);
  const nlohmann::json j = nlohmann::json::parse(in);
  ASSERT_EQ(j["patches"].size(), report->patches_total);
  size_t faces = 0;
  for (const auto& p : j["patches"]) {
    for (const char* key : {"id", "input_faces", "boundary_faces", "prompt_tokens", "generated_tokens", "output_faces",
                            "stop_reason", "displacement", "seconds", "tokens_per_second"})
      EXPECT_TRUE(p.contains(key)) << key;
    EXPECT_EQ(p["stop_reason"], "eos");
    faces += p["output_faces"].get<size_t>();
  }
  EXPECT_EQ(faces, j["output"]["faces"].get<size_t>());
  for (const char* stage : {"load", "segment", "order", "prepare", "generate", "assemble", "finish", "write", "total"})
    EXPECT_TRUE(j["seconds"].contains(stage)) << stage;
  // Later patches have boundary faces and a prompt longer than BOS.
  EXPECT_GT(j["patches"][1]["boundary_faces"].get<int>(), 0);
  EXPECT_GT(j["patches"][1]["prompt_tokens"].get<int>(), 1);

  // Dump: labels for every input face, and an input and generated mesh per patch.
  std::ifstream labels(o.dump_dir + "/labels.txt");
  size_t n_labels = 0;
  for (std::string line; std::getline(labels, line);) ++n_labels;
  EXPECT_EQ(n_labels, report->input_faces);
  char name[64];
  std::snprintf(name, sizeof(name), "/patch_%04d_generated.ply", 0);
  EXPECT_TRUE(read_mesh(o.dump_dir + name).ok());
  std::snprintf(name, sizeof(name), "/patch_%04d_input.ply", 0);
  EXPECT_TRUE(read_mesh(o.dump_dir + name).ok());

  auto coloured = read_mesh(o.output_path);
  ASSERT_TRUE(coloured.ok());
  ASSERT_EQ(coloured->face_colors.size(), coloured->n_faces());
  std::set<Rgb> colours(coloured->face_colors.begin(), coloured->face_colors.end());
  EXPECT_GT(colours.size(), 1u);

  // A face budget stops early, says so, and still writes what was made.
  o.max_faces = 600;
  o.report_path.clear();
  o.dump_dir.clear();
  auto partial = run_meshmosaic(o);
  ASSERT_TRUE(partial.ok());
  EXPECT_TRUE(partial->stopped_at_max_faces);
  EXPECT_LT(partial->patches_generated, partial->patches_total);
  EXPECT_LT(partial->output_faces, report->output_faces);
}

TEST(Oracle, SameSeedSameOutput) {
  testing_util::TempDir dir;
  RunOptions o;
  o.input_path = testing_util::data_path("teapot.obj");
  o.oracle = true;
  o.segment = "random";
  o.patch_faces = 300;
  o.output_path = dir.file("a.obj");
  ASSERT_TRUE(run_meshmosaic(o).ok());
  o.output_path = dir.file("b.obj");
  ASSERT_TRUE(run_meshmosaic(o).ok());
  EXPECT_EQ(testing_util::read_bytes(dir.file("a.obj")), testing_util::read_bytes(dir.file("b.obj")));
}

TEST(Pipeline, BadOptionsFailBeforeAnyWork) {
  testing_util::TempDir dir;
  const auto with = [&](auto change) {
    RunOptions o;
    o.input_path = testing_util::data_path("boat.obj");
    o.output_path = dir.file("out.obj");
    o.oracle = true;
    change(o);
    return run_meshmosaic(o);
  };
  struct Case {
    const char* name;
    std::function<void(RunOptions&)> change;
    ErrorCode code;
  };
  testing_util::write_bytes(dir.file("labels.txt"), "0\n1\n");
  const std::vector<Case> cases = {
      {"patch_faces", [](RunOptions& o) { o.patch_faces = -1; }, ErrorCode::usage},
      {"up", [](RunOptions& o) { o.up_axis = 3; }, ErrorCode::usage},
      {"margin", [](RunOptions& o) { o.boundary_margin = -1; }, ErrorCode::usage},
      {"tokens", [](RunOptions& o) { o.max_patch_tokens = 0; }, ErrorCode::usage},
      {"temperature", [](RunOptions& o) { o.temperature = -0.5f; }, ErrorCode::usage},
      {"candidates_0", [](RunOptions& o) { o.candidates = 0; }, ErrorCode::usage},
      {"candidates_max", [](RunOptions& o) { o.candidates = kMaxCandidates + 1; }, ErrorCode::usage},
      {"parallel_negative", [](RunOptions& o) { o.parallel_patches = -1; }, ErrorCode::usage},
      {"parallel_max", [](RunOptions& o) { o.parallel_patches = kMaxParallelPatches + 1; }, ErrorCode::usage},
      {"sequences_max", [](RunOptions& o) { o.candidates = 16, o.parallel_patches = 5; }, ErrorCode::usage},
      {"candidate_temperature", [](RunOptions& o) { o.candidate_temperature = -0.5f; }, ErrorCode::usage},
      {"segment", [](RunOptions& o) { o.segment = "kmeans"; }, ErrorCode::usage},
      {"oracle_and_model", [](RunOptions& o) { o.model_path = "m.mmw"; }, ErrorCode::usage},
      {"no_model", [](RunOptions& o) { o.oracle = false; }, ErrorCode::usage},
      {"labels_count", [&](RunOptions& o) { o.segment = "labels:" + dir.file("labels.txt"); }, ErrorCode::bad_input},
      {"report_dir", [&](RunOptions& o) { o.report_path = dir.file("no/report.json"); }, ErrorCode::bad_input},
      {"output_dir", [&](RunOptions& o) { o.output_path = dir.file("no/out.obj"); }, ErrorCode::bad_input},
  };
  for (const Case& c : cases) {
    auto r = with(c.change);
    ASSERT_FALSE(r.ok()) << c.name;
    EXPECT_EQ(r.status().code(), c.code) << c.name << ": " << r.status().message();
    EXPECT_FALSE(std::filesystem::exists(dir.file("out.obj"))) << c.name;
  }
  auto no_model = with([](RunOptions& o) { o.oracle = false; });
  EXPECT_NE(no_model.status().message().find("--model"), std::string::npos);
}

TEST(Pipeline, LabelsModeUsesTheGivenPatches) {
  testing_util::TempDir dir;
  auto mesh = read_mesh(testing_util::data_path("boat.obj"));
  ASSERT_TRUE(mesh.ok());
  std::string labels;
  for (size_t f = 0; f < mesh->n_faces(); ++f) labels += (f < mesh->n_faces() / 2 ? "4\n" : "7\n");
  testing_util::write_bytes(dir.file("labels.txt"), labels);
  RunOptions o;
  o.input_path = testing_util::data_path("boat.obj");
  o.output_path = dir.file("out.obj");
  o.oracle = true;
  o.segment = "labels:" + dir.file("labels.txt");
  auto report = run_meshmosaic(o);
  ASSERT_TRUE(report.ok()) << report.status().message();
  EXPECT_GE(report->patches_total, 2u);  // two labels, split further where not edge-connected
}

TEST(Pipeline, LabelsCountTheInputFilesFaces) {
  // Degenerate faces in the file are dropped by cleaning; the labels file still has a line for
  // each, and the others keep their own labels.
  testing_util::TempDir dir;
  auto boat = read_mesh(testing_util::data_path("boat.obj"));
  ASSERT_TRUE(boat.ok());
  Mesh input;
  input.vertices = boat->vertices;
  std::string labels;
  std::vector<int32_t> expected;  // per face of the cleaned boat, before splitting
  for (size_t f = 0; f < boat->n_faces(); ++f) {
    if (f % 9 == 4) {
      input.faces.push_back({boat->faces[f][0], boat->faces[f][1], boat->faces[f][0]});
      labels += "99\n";
    }
    input.faces.push_back(boat->faces[f]);
    const int32_t label = f < boat->n_faces() / 2 ? 4 : 7;
    labels += std::to_string(label) + "\n";
    expected.push_back(label);
  }
  ASSERT_TRUE(write_mesh(dir.file("in.obj"), input).ok());
  testing_util::write_bytes(dir.file("labels.txt"), labels);
  Mesh cleaned = *boat;
  clean_mesh(cleaned);
  ASSERT_EQ(cleaned.n_faces(), boat->n_faces());
  split_disconnected_labels(cleaned, expected);
  RunOptions o;
  o.input_path = dir.file("in.obj");
  o.output_path = dir.file("out.obj");
  o.oracle = true;
  o.segment = "labels:" + dir.file("labels.txt");
  o.dump_dir = dir.file("dump");
  auto report = run_meshmosaic(o);
  ASSERT_TRUE(report.ok()) << report.status().message();
  // The dump has a line per face of the file too (a dropped face takes the label of the face
  // before it), so it reads back as the same patches.
  std::string dumped;
  for (size_t f = 0, kept = 0; f < boat->n_faces(); ++f) {
    if (f % 9 == 4) dumped += std::to_string(expected[kept - 1]) + "\n";
    dumped += std::to_string(expected[kept++]) + "\n";
  }
  EXPECT_EQ(testing_util::read_bytes(dir.file("dump/labels.txt")), dumped);
  const std::string first_output = testing_util::read_bytes(o.output_path);
  std::filesystem::rename(dir.file("dump/labels.txt"), dir.file("dumped.txt"));
  o.segment = "labels:" + dir.file("dumped.txt");
  auto again = run_meshmosaic(o);
  ASSERT_TRUE(again.ok()) << again.status().message();
  EXPECT_EQ(testing_util::read_bytes(dir.file("dump/labels.txt")), dumped);
  EXPECT_EQ(testing_util::read_bytes(o.output_path), first_output);
  // One label too few for the file's faces (though as many as the cleaned mesh has).
  testing_util::write_bytes(dir.file("short.txt"), labels.substr(labels.find('\n') + 1));
  o.segment = "labels:" + dir.file("short.txt");
  auto short_labels = run_meshmosaic(o);
  ASSERT_FALSE(short_labels.ok());
  EXPECT_EQ(short_labels.status().message(), dir.file("short.txt") + ": " + std::to_string(input.n_faces() - 1) +
                                                 " labels for a mesh of " + std::to_string(input.n_faces()) + " faces");
}

}  // namespace
}  // namespace mm
