// The apps as a user runs them: exit codes, one-line errors, no partial output.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <set>
#include <thread>

#include "../mesh/shapes.h"
#include "../mesh/test_util.h"
#include <nlohmann/json.hpp>

#include "meshmosaic/core/random.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/mesh/preprocess.h"

namespace mm {
namespace {

using testing_util::TempDir;

struct RunResult {
  int exit_code = -1;
  std::string out, err;
};

// `env` ("NAME=value ...") is set for the command only. The tools run on one thread unless the
// command says --threads: ctest runs tests side by side, and an OpenMP team larger than the cores
// left to it waits at every barrier for a descheduled thread (3x slower on 2 busy cores).
RunResult run(const std::string& args, const TempDir& dir, const std::string& env = "") {
  const std::string out = dir.file("stdout.txt"), err = dir.file("stderr.txt");
  const std::string cmd = "env OMP_NUM_THREADS=1 " + env + " " + std::string(MM_BINARY_DIR) + "/" + args + " > " +
                          out + " 2> " + err + " < /dev/null";
  const int status = std::system(cmd.c_str());
  RunResult r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = testing_util::read_bytes(out);
  r.err = testing_util::read_bytes(err);
  return r;
}

size_t count_lines(const std::string& s) { return std::count(s.begin(), s.end(), '\n'); }

// A tiny random model, made the way a user would.
std::string make_tiny_model(const TempDir& dir, int seed = 1) {
  const std::string path = dir.file("tiny" + std::to_string(seed) + ".mmw");
  if (run("meshmosaic-weights random --preset tiny --seed " + std::to_string(seed) + " " + path, dir).exit_code != 0)
    return "";
  return path;
}

TEST(MeshmosaicCli, OracleGivesBackTheInputThroughPly) {
  TempDir dir;
  const std::string ply = dir.file("spot.ply"), obj = dir.file("spot.obj");
  ASSERT_EQ(run("meshmosaic --oracle " + testing_util::data_path("spot.obj") + " " + ply, dir).exit_code, 0);
  const RunResult back = run("meshmosaic --oracle --quiet --segment none " + ply + " " + obj, dir);
  ASSERT_EQ(back.exit_code, 0);
  EXPECT_EQ(back.err, "");
  auto original = read_mesh(testing_util::data_path("spot.obj"));
  auto result = read_mesh(obj);
  ASSERT_TRUE(original.ok() && result.ok());
  // Requantized per patch: faces collapsed by quantization may go, nothing is added.
  EXPECT_LE(result->n_faces(), original->n_faces());
  EXPECT_GE(result->n_faces(), original->n_faces() * 99 / 100);
}

TEST(MeshmosaicCli, TinyRandomModelEndToEnd) {
  TempDir dir;
  const std::string model = make_tiny_model(dir);
  ASSERT_FALSE(model.empty());
  const std::string spot = testing_util::data_path("spot.obj");
  const std::string common = " --model " + model + " --max-patch-tokens 240 --patch-faces 1500 --grammar";
  const RunResult r = run("meshmosaic " + spot + " " + dir.file("a.obj") + common + " --seed 7 --threads 1 --report " + dir.file("a.json"), dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto mesh = read_mesh(dir.file("a.obj"));
  ASSERT_TRUE(mesh.ok()) << mesh.status().message();
  EXPECT_GT(mesh->n_faces(), 0u);
  const auto report = nlohmann::json::parse(testing_util::read_bytes(dir.file("a.json")));
  EXPECT_EQ(report["output"]["faces"].get<size_t>(), mesh->n_faces());
  ASSERT_GE(report["patches"].size(), 2u);
  EXPECT_EQ(report["patches"].size(), report["patches_total"].get<size_t>());
  for (const auto& p : report["patches"]) {
    EXPECT_LE(p["generated_tokens"].get<int>(), 240);
    const std::string stop = p["stop_reason"];
    EXPECT_TRUE(stop == "eos" || stop == "budget" || stop == "no_token" || stop == "decode_failure") << stop;
    EXPECT_GE(p["prompt_tokens"].get<int>(), 1);
  }
  EXPECT_NE(report["generator"].get<std::string>().find("model "), std::string::npos);

  // Same seed, same bytes, at any thread count; another seed, another mesh.
  // (Threads > 1 only where needed: with a model this small, parallel regions cost more than
  // they save, and much more when ctest runs tests side by side.)
  ASSERT_EQ(run("meshmosaic " + spot + " " + dir.file("b.obj") + common + " --seed 7 --threads 2 -q", dir).exit_code, 0);
  EXPECT_EQ(testing_util::read_bytes(dir.file("a.obj")), testing_util::read_bytes(dir.file("b.obj")));
  ASSERT_EQ(run("meshmosaic " + spot + " " + dir.file("d.obj") + common + " --seed 8 --threads 1 -q", dir).exit_code, 0);
  EXPECT_NE(testing_util::read_bytes(dir.file("a.obj")), testing_util::read_bytes(dir.file("d.obj")));
}

// All MeshMosaic extensions on: global cloud, boundary GRU and boundary prefix reach the engine.
TEST(MeshmosaicCli, TinyRandomModelWithExtensionsEndToEnd) {
  TempDir dir;
  const std::string model = dir.file("tinyx.mmw");
  ASSERT_EQ(run("meshmosaic-weights random --preset tiny --extensions gru,global,prefix " + model, dir).exit_code, 0);
  const RunResult r = run("meshmosaic " + testing_util::data_path("spot.obj") + " " + dir.file("x.obj") + " --model " +
                              model + " --max-patch-tokens 120 --patch-faces 1500 --grammar --threads 1 -q --report " +
                              dir.file("x.json"),
                          dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto report = nlohmann::json::parse(testing_util::read_bytes(dir.file("x.json")));
  EXPECT_NE(report["generator"].get<std::string>().find("global gru prefix"), std::string::npos);
  size_t with_prefix = 0;
  for (const auto& p : report["patches"]) {
    // The prompt is the boundary's tokens then BOS: longer than [BOS] exactly when there is a boundary.
    EXPECT_EQ(p["prompt_tokens"].get<int>() > 1, p["boundary_faces"].get<int>() > 0);
    with_prefix += p["prompt_tokens"].get<int>() > 1;
  }
  EXPECT_GE(with_prefix, 1u);
}

TEST(MeshmosaicCli, HelpAndVersion) {
  TempDir dir;
  const RunResult help = run("meshmosaic --help", dir);
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_NE(help.out.find("--threads"), std::string::npos);
  const RunResult version = run("meshmosaic --version", dir);
  EXPECT_EQ(version.exit_code, 0);
  EXPECT_NE(version.out.find("meshmosaic "), std::string::npos);
}

// glTF in and out: the oracle gives the scene's triangles back as a GLB; what the reader skips is
// one note line (none with --quiet); a broken GLB is one error line, exit 2, no output.
TEST(MeshmosaicCli, GltfInAndOut) {
  TempDir dir;
  const std::string samples = testing_util::data_path("gltf/");
  const RunResult oracle = run("meshmosaic --oracle " + samples + "hierarchy.glb " + dir.file("h.glb") + " --report " +
                                   dir.file("h.json"), dir);
  ASSERT_EQ(oracle.exit_code, 0) << oracle.err;
  auto back = read_mesh(dir.file("h.glb"));
  ASSERT_TRUE(back.ok()) << back.status().message();
  EXPECT_EQ(back->n_faces(), 36u);
  EXPECT_EQ(oracle.err.find("note:"), std::string::npos) << oracle.err;

  const RunResult noted = run("meshmosaic --oracle " + samples + "modes.gltf " + dir.file("m.ply") + " --report " +
                                  dir.file("m.json"), dir);
  ASSERT_EQ(noted.exit_code, 0) << noted.err;
  EXPECT_NE(noted.err.find("meshmosaic: note: " + samples + "modes.gltf: skipped 2 point or line primitive(s)"),
            std::string::npos) << noted.err;
  const auto report = nlohmann::json::parse(testing_util::read_bytes(dir.file("m.json")));
  EXPECT_EQ(report["input"]["notes"].size(), 1u);
  EXPECT_EQ(run("meshmosaic --oracle -q " + samples + "modes.gltf " + dir.file("q.ply"), dir).err, "");

  const std::string glb = testing_util::read_bytes(samples + "cube.glb");
  testing_util::write_bytes(dir.file("cut.glb"), glb.substr(0, glb.size() - 9));
  const RunResult bad = run("meshmosaic --oracle " + dir.file("cut.glb") + " " + dir.file("cut-out.glb"), dir);
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_EQ(count_lines(bad.err), 1u) << bad.err;
  EXPECT_NE(bad.err.find(dir.file("cut.glb") + ": GLB header gives length"), std::string::npos) << bad.err;
  EXPECT_FALSE(std::filesystem::exists(dir.file("cut-out.glb")));
}

// The demo model on a GLB, written as a GLB with patch colours.
TEST(MeshmosaicCli, DemoModelOnAGlb) {
  TempDir dir;
  const RunResult r = run("meshmosaic " + testing_util::data_path("gltf/cube.glb") + " " + dir.file("c.glb") +
                              " --color-patches --max-patch-tokens 300 -q", dir, "MESHMOSAIC_MODEL=");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto mesh = read_mesh(dir.file("c.glb"));
  ASSERT_TRUE(mesh.ok()) << mesh.status().message();
  EXPECT_GT(mesh->n_faces(), 0u);
  EXPECT_NE(testing_util::read_bytes(dir.file("c.glb")).find("COLOR_0"), std::string::npos);
}

// --keep-colors: the input's vertex colours reach the output's vertices (here a colour that is a
// linear function of the position, so each output vertex must get nearly its own position's).
TEST(MeshmosaicCli, KeepColorsCarriesVertexColours) {
  TempDir dir;
  auto spot = read_mesh(testing_util::data_path("spot.obj"));
  ASSERT_TRUE(spot.ok());
  const BoundingBox box = bounding_box(*spot);
  const auto color_at = [&](const Vec3& p) {
    Rgb c;
    for (int a = 0; a < 3; ++a) c[a] = static_cast<uint8_t>(std::lround(255 * (p[a] - box.min[a]) / box.extent()[a]));
    return c;
  };
  for (const Vec3& v : spot->vertices) spot->vertex_colors.push_back(color_at(v));
  ASSERT_TRUE(write_mesh(dir.file("spot.ply"), *spot).ok());
  for (const char* out : {"o.ply", "o.obj", "o.glb"}) {
    const RunResult r = run("meshmosaic --oracle -q --keep-colors " + dir.file("spot.ply") + " " + dir.file(out), dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    auto back = read_mesh(dir.file(out));
    ASSERT_TRUE(back.ok()) << back.status().message();
    ASSERT_EQ(back->vertex_colors.size(), back->n_vertices()) << out;
    double worst = 0;
    for (size_t i = 0; i < back->n_vertices(); ++i)
      for (int a = 0; a < 3; ++a)
        worst = std::max(worst, std::abs(double(back->vertex_colors[i][a]) - color_at(back->vertices[i])[a]));
    EXPECT_LE(worst, 3.0) << out;  // requantized positions and rounding, a few levels at most
  }
  const RunResult both = run("meshmosaic --oracle --keep-colors --color-patches " + dir.file("spot.ply") + " " +
                                 dir.file("x.ply"), dir);
  EXPECT_EQ(both.exit_code, 1);
  EXPECT_EQ(count_lines(both.err), 1u) << both.err;
  const RunResult plain = run("meshmosaic --oracle --keep-colors " + testing_util::data_path("boat.obj") + " " +
                                  dir.file("b.ply"), dir);
  EXPECT_EQ(plain.exit_code, 0);
  EXPECT_NE(plain.err.find("has no vertex or face colours; --keep-colors keeps none"), std::string::npos) << plain.err;
}

// --keep-colors from the other colour sources, each file written here by hand rather than by our
// writers: an OBJ of `v x y z r g b` records and a glTF whose COLOR_0 is float VEC3 (the colour
// again a linear function of the position), and a coloured PLY point cloud.
TEST(MeshmosaicCli, KeepColorsFromObjGltfAndAColouredPointCloud) {
  TempDir dir;
  auto spot = read_mesh(testing_util::data_path("spot.obj"));
  ASSERT_TRUE(spot.ok());
  const BoundingBox box = bounding_box(*spot);
  const auto channel_at = [&](const Vec3& p, int a) { return (p[a] - box.min[a]) / box.extent()[a]; };
  std::string obj;
  std::vector<float> floats;  // positions, then colours
  for (const Vec3& v : spot->vertices) {
    char line[160];
    std::snprintf(line, sizeof(line), "v %.17g %.17g %.17g %.9f %.9f %.9f\n", v.x(), v.y(), v.z(), channel_at(v, 0),
                  channel_at(v, 1), channel_at(v, 2));
    obj += line;
    for (int a = 0; a < 3; ++a) floats.push_back(static_cast<float>(v[a]));
  }
  for (const Vec3& v : spot->vertices)
    for (int a = 0; a < 3; ++a) floats.push_back(static_cast<float>(channel_at(v, a)));
  std::vector<uint32_t> indices;
  for (const Face& f : spot->faces) {
    obj += "f " + std::to_string(f[0] + 1) + " " + std::to_string(f[1] + 1) + " " + std::to_string(f[2] + 1) + "\n";
    indices.insert(indices.end(), f.begin(), f.end());
  }
  testing_util::write_bytes(dir.file("spot.obj"), obj);
  std::string bin(reinterpret_cast<const char*>(floats.data()), 4 * floats.size());
  bin.append(reinterpret_cast<const char*>(indices.data()), 4 * indices.size());
  testing_util::write_bytes(dir.file("spot.bin"), bin);
  const size_t n = spot->n_vertices(), block = 12 * n;
  const nlohmann::json gltf = {
      {"asset", {{"version", "2.0"}}},
      {"buffers", {{{"byteLength", bin.size()}, {"uri", "spot.bin"}}}},
      {"bufferViews", {{{"buffer", 0}, {"byteLength", block}},
                       {{"buffer", 0}, {"byteOffset", block}, {"byteLength", block}},
                       {{"buffer", 0}, {"byteOffset", 2 * block}, {"byteLength", 4 * indices.size()}}}},
      {"accessors", {{{"bufferView", 0}, {"componentType", 5126}, {"count", n}, {"type", "VEC3"}},
                     {{"bufferView", 1}, {"componentType", 5126}, {"count", n}, {"type", "VEC3"}},
                     {{"bufferView", 2}, {"componentType", 5125}, {"count", indices.size()}, {"type", "SCALAR"}}}},
      {"meshes", {{{"primitives", {{{"attributes", {{"POSITION", 0}, {"COLOR_0", 1}}}, {"indices", 2}}}}}}},
      {"nodes", {{{"mesh", 0}}}},
      {"scenes", {{{"nodes", {0}}}}},
      {"scene", 0}};
  testing_util::write_bytes(dir.file("spot.gltf"), gltf.dump());
  for (const char* in : {"spot.obj", "spot.gltf"}) {
    const RunResult r = run("meshmosaic --oracle -q --keep-colors " + dir.file(in) + " " + dir.file("o.ply"), dir);
    ASSERT_EQ(r.exit_code, 0) << in << ": " << r.err;
    auto back = read_mesh(dir.file("o.ply"));
    ASSERT_TRUE(back.ok()) << back.status().message();
    ASSERT_EQ(back->vertex_colors.size(), back->n_vertices()) << in;
    double worst = 0;
    for (size_t i = 0; i < back->n_vertices(); ++i)
      for (int a = 0; a < 3; ++a)
        worst = std::max(worst, std::abs(back->vertex_colors[i][a] - 255 * channel_at(back->vertices[i], a)));
    EXPECT_LE(worst, 3.0) << in;  // requantized positions and rounding, a few levels at most
  }

  // A PLY point cloud, red where x > 0 and blue elsewhere, on the unit sphere, through the demo
  // model (--oracle needs faces). An output vertex takes the colour of the input surface nearest
  // to it; on a sphere that lies on its side of x = 0 unless it is near the plane.
  Rng rng(3);
  std::string ply = "ply\nformat ascii 1.0\nelement vertex 1500\nproperty double x\nproperty double y\n"
                    "property double z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n";
  for (int i = 0; i < 1500; ++i) {
    Vec3 d(rng.uniform() * 2 - 1, rng.uniform() * 2 - 1, rng.uniform() * 2 - 1);
    if (d.norm() < 1e-3 || d.norm() > 1) {
      --i;
      continue;
    }
    d.normalize();
    char line[160];
    std::snprintf(line, sizeof(line), "%.17g %.17g %.17g %s\n", d.x(), d.y(), d.z(), d.x() > 0 ? "255 0 0" : "0 0 255");
    ply += line;
  }
  testing_util::write_bytes(dir.file("ball.ply"), ply);
  const RunResult cloud = run("meshmosaic --segment random --max-patch-tokens 120 -q --keep-colors " +
                                  dir.file("ball.ply") + " " + dir.file("ball-out.ply"), dir, "MESHMOSAIC_MODEL=");
  ASSERT_EQ(cloud.exit_code, 0) << cloud.err;
  auto out = read_mesh(dir.file("ball-out.ply"));
  ASSERT_TRUE(out.ok()) << out.status().message();
  ASSERT_GT(out->n_vertices(), 0u);
  ASSERT_EQ(out->vertex_colors.size(), out->n_vertices());
  const Rgb red{255, 0, 0}, blue{0, 0, 255};
  size_t sided = 0;
  std::set<Rgb> seen;
  for (size_t i = 0; i < out->n_vertices(); ++i) {
    const Rgb& c = out->vertex_colors[i];
    seen.insert(c);
    EXPECT_TRUE(c == red || c == blue) << "vertex " << i << ": " << int(c[0]) << " " << int(c[1]) << " " << int(c[2]);
    const double x = out->vertices[i].x();
    if (std::abs(x) > 0.25) {
      EXPECT_EQ(c, x > 0 ? red : blue) << "vertex " << i << " at x = " << x;
      ++sided;
    }
  }
  EXPECT_GT(sided, out->n_vertices() / 4);
  EXPECT_EQ(seen.size(), 2u);  // both halves' colours reach the output
}

// Point clouds in: points sampled from spot (as .xyz with normals, a PLY of vertices only, a
// .npy) run through the pipeline with a tiny model, segmented over their neighbour graph in
// patches of at most --patch-faces points; the demo model runs on one too. What needs faces
// (--oracle, --fallback decimate) is a usage error; too few points an input error.
TEST(MeshmosaicCli, PointCloudsIn) {
  TempDir dir;
  auto spot = read_mesh(testing_util::data_path("spot.obj"));
  ASSERT_TRUE(spot.ok());
  auto samples = sample_surface(*spot, 6000, 11);
  ASSERT_TRUE(samples.ok());
  std::string xyz, ply = "ply\nformat ascii 1.0\nelement vertex 6000\nproperty double x\nproperty double y\n"
                         "property double z\nend_header\n";
  std::vector<float> npy_values;
  for (size_t i = 0; i < samples->points.size(); ++i) {
    const Vec3& p = samples->points[i];
    const Vec3& n = samples->normals[i];
    char line[256];
    std::snprintf(line, sizeof(line), "%.17g %.17g %.17g %.17g %.17g %.17g\n", p.x(), p.y(), p.z(), n.x(), n.y(), n.z());
    xyz += line;
    std::snprintf(line, sizeof(line), "%.17g %.17g %.17g\n", p.x(), p.y(), p.z());
    ply += line;
    for (int a = 0; a < 3; ++a) npy_values.push_back(static_cast<float>(p[a]));
  }
  testing_util::write_bytes(dir.file("spot.xyz"), xyz);
  testing_util::write_bytes(dir.file("spot.ply"), ply);
  std::string header = "{'descr': '<f4', 'fortran_order': False, 'shape': (6000, 3), }";
  while ((10 + header.size() + 1) % 64) header += ' ';
  header += '\n';
  std::string npy = std::string("\x93NUMPY\x01\x00", 8);
  const uint16_t header_length = static_cast<uint16_t>(header.size());
  npy.append(reinterpret_cast<const char*>(&header_length), 2);
  npy += header;
  npy.append(reinterpret_cast<const char*>(npy_values.data()), npy_values.size() * sizeof(float));
  testing_util::write_bytes(dir.file("spot.npy"), npy);

  const std::string model = make_tiny_model(dir);
  ASSERT_FALSE(model.empty());
  for (const char* input : {"spot.xyz", "spot.ply", "spot.npy"}) {
    const std::string report_path = dir.file(std::string(input) + ".json");
    const RunResult r = run("meshmosaic --model " + model + " --max-patch-tokens 60 --patch-faces 1000 --threads 1 " +
                                dir.file(input) + " " + dir.file("out.obj") + " --report " + report_path, dir);
    ASSERT_EQ(r.exit_code, 0) << input << ": " << r.err;
    EXPECT_NE(r.err.find("a point cloud of 6000 points"), std::string::npos) << r.err;
    EXPECT_EQ(r.err.find("normals estimated") != std::string::npos, std::string(input) != "spot.xyz") << r.err;
    const auto report = nlohmann::json::parse(testing_util::read_bytes(report_path));
    EXPECT_EQ(report["input"]["points"], 6000);
    EXPECT_GE(report["patches_total"].get<size_t>(), 6u);
    for (const auto& p : report["patches"]) EXPECT_LE(p["input_faces"].get<int>(), 1000) << input;
    auto out = read_mesh(dir.file("out.obj"));
    ASSERT_TRUE(out.ok()) << out.status().message();
    EXPECT_GT(out->n_faces(), 0u);
  }
  // The demo model, random segmentation.
  const RunResult demo = run("meshmosaic --segment random --max-patch-tokens 120 -q " + dir.file("spot.ply") + " " +
                                 dir.file("demo.glb"), dir, "MESHMOSAIC_MODEL=");
  ASSERT_EQ(demo.exit_code, 0) << demo.err;
  auto demo_out = read_mesh(dir.file("demo.glb"));
  ASSERT_TRUE(demo_out.ok()) << demo_out.status().message();
  EXPECT_GT(demo_out->n_faces(), 0u);

  for (const std::string& bad : {std::string("--oracle"), "--model " + model + " --fallback decimate"}) {
    const RunResult r = run("meshmosaic " + bad + " " + dir.file("spot.xyz") + " " + dir.file("bad.obj"), dir);
    EXPECT_EQ(r.exit_code, 1) << bad << ": " << r.err;
    EXPECT_EQ(count_lines(r.err), 1u) << r.err;
    EXPECT_NE(r.err.find("needs an input with faces"), std::string::npos) << r.err;
  }
  testing_util::write_bytes(dir.file("few.xyz"), "0 0 0\n1 0 0\n0 1 0\n0 0 1\n");
  const RunResult few = run("meshmosaic --model " + model + " " + dir.file("few.xyz") + " " + dir.file("few.obj"), dir);
  EXPECT_EQ(few.exit_code, 2) << few.err;
  EXPECT_NE(few.err.find("4 points; a point cloud needs 64 at least"), std::string::npos) << few.err;
  EXPECT_FALSE(std::filesystem::exists(dir.file("few.obj")));

  // A point cloud as the evaluation's reference: spot against as many of its own samples (another
  // stream than the evaluation's) as the evaluation takes fits as well as two samplings of it.
  auto dense = sample_surface(*spot, 100000, 12);
  ASSERT_TRUE(dense.ok());
  std::string dense_text;
  for (const Vec3& p : dense->points) {
    char line[96];
    std::snprintf(line, sizeof(line), "%.9g %.9g %.9g\n", p.x(), p.y(), p.z());
    dense_text += line;
  }
  testing_util::write_bytes(dir.file("dense.xyz"), dense_text);
  const RunResult eval = run("meshmosaic-eval --json " + dir.file("dense.xyz") + " " + testing_util::data_path("spot.obj"), dir);
  ASSERT_EQ(eval.exit_code, 0) << eval.err;
  const auto metrics = nlohmann::json::parse(eval.out);
  EXPECT_EQ(metrics["reference"]["faces"], 0);
  const RunResult twice = run("meshmosaic-eval --json --independent-samples " + testing_util::data_path("spot.obj") +
                                  " " + testing_util::data_path("spot.obj"), dir);
  ASSERT_EQ(twice.exit_code, 0) << twice.err;
  const auto sampled = nlohmann::json::parse(twice.out);
  for (const char* metric : {"f1", "nc", "cd_l1"})
    EXPECT_NEAR(metrics["metrics"][metric].get<double>(), sampled["metrics"][metric].get<double>(),
                0.02 * sampled["metrics"][metric].get<double>())
        << metric;
}

// One list of formats: --formats, every app's help and the README's format table agree with it.
TEST(MeshmosaicCli, OneListOfFormats) {
  TempDir dir;
  const RunResult formats = run("meshmosaic --formats", dir);
  ASSERT_EQ(formats.exit_code, 0);
  EXPECT_EQ(count_lines(formats.out), mesh_formats().size());
  const std::string readme = testing_util::read_bytes(std::string(MESHMOSAIC_SOURCE_DIR) + "/README.md");
  for (const MeshFormatInfo& f : mesh_formats()) {
    EXPECT_NE(formats.out.find(std::string(f.extension) + "  " + std::string(f.name)), std::string::npos);
    EXPECT_NE(readme.find("| `" + std::string(f.extension) + "` |"), std::string::npos) << f.extension;
  }
  // An app's help offers the point cloud formats only where it reads point clouds; every app that
  // takes a mesh names the mesh formats.
  const std::pair<const char*, bool> apps[] = {
      {"meshmosaic", true},           {"meshmosaic-eval", true},    {"meshmosaic-render", true},
      {"meshmosaic-tokenize", false}, {"meshmosaic-trainset", false}, {"meshmosaic-convert", false},
      {"meshmosaic-bench", false}};
  for (const auto& [app, reads_points] : apps) {
    const RunResult help = run(std::string(app) + " --help", dir);
    ASSERT_EQ(help.exit_code, 0) << app;
    EXPECT_NE(help.out.find(mesh_extensions(true)), std::string::npos) << app;
    EXPECT_EQ(help.out.find(mesh_extensions()) != std::string::npos, reads_points) << app << ":\n" << help.out;
    for (const MeshFormatInfo& f : mesh_formats())
      if (f.points_only && !reads_points) {
        EXPECT_EQ(help.out.find(std::string(f.extension) + " "), std::string::npos) << app << ": " << f.extension;
        EXPECT_EQ(help.out.find(std::string(f.extension) + ")"), std::string::npos) << app << ": " << f.extension;
      }
    EXPECT_EQ(run(std::string(app) + " --formats", dir).out, formats.out) << app;
  }
}

// Width and height from a PNG's header (its IHDR chunk), 0 x 0 when it is not a PNG.
std::pair<uint32_t, uint32_t> png_size(const std::string& path) {
  const std::string bytes = testing_util::read_bytes(path);
  if (bytes.size() < 24 || bytes.compare(0, 8, "\x89PNG\r\n\x1a\n") != 0 || bytes.compare(12, 4, "IHDR") != 0) return {0, 0};
  const auto be32 = [&](size_t at) {
    uint32_t v = 0;
    for (size_t i = 0; i < 4; ++i) v = (v << 8) | static_cast<uint8_t>(bytes[at + i]);
    return v;
  };
  return {be32(16), be32(20)};
}

TEST(RenderCli, PicturesAndTheirErrors) {
  TempDir dir;
  const std::string spot = testing_util::data_path("spot.obj"), boat = testing_util::data_path("boat.obj");
  const std::string png = dir.file("pair.png");
  const RunResult ok = run("meshmosaic-render " + spot + " " + boat + " --out " + png + " --views iso,front,top --size 64", dir);
  ASSERT_EQ(ok.exit_code, 0) << ok.err;
  EXPECT_EQ(ok.err, "");
  EXPECT_EQ(png_size(png), (std::pair<uint32_t, uint32_t>{128, 192}));

  // Labels colour the faces: one label per face, as --segment labels: reads them.
  auto mesh = read_mesh(boat);
  ASSERT_TRUE(mesh.ok());
  std::string labels;
  for (size_t f = 0; f < mesh->n_faces(); ++f) labels += std::to_string(f % 3) + "\n";
  testing_util::write_bytes(dir.file("boat.labels"), labels);
  const RunResult labelled = run("meshmosaic-render " + boat + " --labels " + dir.file("boat.labels") + " --out " +
                                     dir.file("labelled.png") + " --same-frame --no-edges --up z",
                                 dir);
  EXPECT_EQ(labelled.exit_code, 0) << labelled.err;
  EXPECT_EQ(png_size(dir.file("labelled.png")), (std::pair<uint32_t, uint32_t>{320, 320}));

  testing_util::write_bytes(dir.file("short.labels"), "0\n1\n");
  struct Case {
    std::string args;
    int exit_code;
    const char* message;
  };
  const std::string out = " --out " + dir.file("bad.png");
  const Case cases[] = {
      {dir.file("missing.obj") + out, 2, "missing.obj"},
      {spot + out + " --views iso,back", 1, "back"},
      {spot + out + " --size 8", 1, "--size"},
      {spot + out + " --up w", 1, "--up"},
      {spot + " --out " + dir.file("no/dir/x.png"), 2, "no/dir/x.png"},
      {spot + out + " --labels " + dir.file("boat.labels") + " --labels " + dir.file("boat.labels"), 1, "more --labels"},
      {spot + out + " --labels " + dir.file("short.labels"), 2, "short.labels"},
      {spot + out + " --bogus", 1, "--bogus"},
  };
  for (const Case& c : cases) {
    const RunResult r = run("meshmosaic-render " + c.args, dir);
    EXPECT_EQ(r.exit_code, c.exit_code) << c.args << ": " << r.err;
    EXPECT_EQ(count_lines(r.err), 1u) << r.err;
    EXPECT_NE(r.err.find(c.message), std::string::npos) << r.err;
    EXPECT_FALSE(std::filesystem::exists(dir.file("bad.png"))) << c.args;
  }
}

TEST(ConvertCli, FormatsBothWays) {
  TempDir dir;
  const std::string spot = testing_util::data_path("spot.obj");
  auto original = read_mesh(spot);
  ASSERT_TRUE(original.ok());
  for (const char* ext : {"glb", "ply", "drc"}) {
    const std::string out = dir.file(std::string("spot.") + ext);
    const RunResult r = run("meshmosaic-convert " + spot + " " + out, dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    auto back = read_mesh(out);
    ASSERT_TRUE(back.ok()) << back.status().message();
    EXPECT_EQ(back->n_faces(), original->n_faces()) << ext;
    EXPECT_EQ(back->n_vertices(), original->n_vertices()) << ext;
  }
  const RunResult to_cloud = run("meshmosaic-convert " + spot + " " + dir.file("spot.xyz"), dir);
  EXPECT_EQ(to_cloud.exit_code, 2);
  EXPECT_NE(to_cloud.err.find("spot.xyz"), std::string::npos);
  const RunResult missing = run("meshmosaic-convert " + dir.file("none.obj") + " " + dir.file("x.obj"), dir);
  EXPECT_EQ(missing.exit_code, 2);
  EXPECT_EQ(count_lines(missing.err), 1u);
  EXPECT_FALSE(std::filesystem::exists(dir.file("x.obj")));
  EXPECT_FALSE(std::filesystem::exists(dir.file("spot.xyz")));
}

// --preview: input | output side by side, each 480 pixels square, written after the output;
// checked before the run, absent after a failed one.
TEST(MeshmosaicCli, PreviewPicture) {
  TempDir dir;
  const std::string spot = testing_util::data_path("spot.obj");
  const RunResult ok = run("meshmosaic --oracle -q " + spot + " " + dir.file("out.obj") + " --preview " + dir.file("p.png"), dir);
  ASSERT_EQ(ok.exit_code, 0) << ok.err;
  EXPECT_EQ(png_size(dir.file("p.png")), (std::pair<uint32_t, uint32_t>{960, 480}));
  const RunResult jpg = run("meshmosaic --oracle " + spot + " " + dir.file("o2.obj") + " --preview " + dir.file("p.jpg"), dir);
  EXPECT_EQ(jpg.exit_code, 1);
  EXPECT_NE(jpg.err.find("p.jpg"), std::string::npos);
  const RunResult no_dir =
      run("meshmosaic --oracle " + spot + " " + dir.file("o3.obj") + " --preview " + dir.file("no/p.png"), dir);
  EXPECT_EQ(no_dir.exit_code, 2);
  const RunResult failed = run("meshmosaic --oracle " + dir.file("none.obj") + " " + dir.file("o4.obj") + " --preview " +
                                   dir.file("p4.png"),
                               dir);
  EXPECT_EQ(failed.exit_code, 2);
  for (const char* name : {"o2.obj", "p.jpg", "o3.obj", "o4.obj", "p4.png"})
    EXPECT_FALSE(std::filesystem::exists(dir.file(name))) << name;
}

size_t count(const std::string& text, const std::string& what) {
  size_t n = 0;
  for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

// Without --model: the shipped demo model (models/demo.mmw), announced once on stderr.
TEST(MeshmosaicCli, WithoutModelTheDemoModelRunsAndSaysSo) {
  TempDir dir;
  const std::string demo = std::string(MESHMOSAIC_SOURCE_DIR) + "/models/demo.mmw";
  ASSERT_TRUE(std::filesystem::exists(demo)) << demo;
  const std::string out = dir.file("boat.obj");
  // A short token budget per patch keeps the three runs cheap; the bytes still tell greedy from sampled.
  const std::string budget = " --max-patch-tokens 250";
  const RunResult r = run("meshmosaic " + testing_util::data_path("boat.obj") + " " + out + " --seed 3" + budget +
                              " --report " + dir.file("r.json"), dir, "MESHMOSAIC_MODEL=");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(count(r.err, "built-in demo model"), 1u) << r.err;
  EXPECT_NE(r.err.find("example meshes"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("--model"), std::string::npos) << r.err;
  auto mesh = read_mesh(out);
  ASSERT_TRUE(mesh.ok()) << mesh.status().message();
  EXPECT_GT(mesh->n_faces(), 0u);
  const auto report = nlohmann::json::parse(testing_util::read_bytes(dir.file("r.json")));
  EXPECT_NE(report["generator"].get<std::string>().find("demo.mmw"), std::string::npos);
  EXPECT_NE(r.err.find("greedy"), std::string::npos) << r.err;

  // The demo model decodes greedily unless --temperature says otherwise.
  const std::string greedy = dir.file("greedy.obj"), hot = dir.file("hot.obj");
  const std::string boat = testing_util::data_path("boat.obj");
  ASSERT_EQ(run("meshmosaic " + boat + " " + greedy + " --seed 3 --quiet --temperature 0" + budget, dir, "MESHMOSAIC_MODEL=").exit_code, 0);
  ASSERT_EQ(run("meshmosaic " + boat + " " + hot + " --seed 3 --quiet --temperature 1" + budget, dir, "MESHMOSAIC_MODEL=").exit_code, 0);
  EXPECT_EQ(testing_util::read_bytes(out), testing_util::read_bytes(greedy));
  EXPECT_NE(testing_util::read_bytes(out), testing_util::read_bytes(hot));
}

// Best of N with the demo model: every patch line lists its candidates' scores, the kept one in
// brackets, the report has them all; out-of-range batch options are usage errors before any work.
TEST(MeshmosaicCli, CandidatesAndParallelPatchesWithTheDemoModel) {
  TempDir dir;
  const std::string boat = testing_util::data_path("boat.obj"), out = dir.file("out.obj");
  const RunResult r = run("meshmosaic " + boat + " " + out + " --candidates 3 --parallel-patches 4 --max-patch-tokens 150 --report " +
                              dir.file("r.json"), dir, "MESHMOSAIC_MODEL=");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_GT(count(r.err, "candidates (fit, tokens, stop):"), 0u) << r.err;
  EXPECT_NE(r.err.find("["), std::string::npos) << r.err;
  const auto report = nlohmann::json::parse(testing_util::read_bytes(dir.file("r.json")));
  EXPECT_EQ(report["candidates"], 3);
  EXPECT_EQ(report["parallel_patches"], 4);
  for (const auto& patch : report["patches"]) {
    ASSERT_EQ(patch["candidates"].size(), 3u);
    EXPECT_TRUE(patch["candidates"][0]["fit"].contains("score"));
  }
  for (const char* bad : {"--candidates 0", "--candidates 17", "--parallel-patches=-1", "--parallel-patches 65",
                          "--candidates 16 --parallel-patches 8", "--candidate-temperature -1"}) {
    const RunResult e = run("meshmosaic " + boat + " " + dir.file("bad.obj") + " " + bad, dir, "MESHMOSAIC_MODEL=");
    EXPECT_EQ(e.exit_code, 1) << bad << ": " << e.err;
    EXPECT_EQ(count(e.err, "meshmosaic: error: "), 1u) << bad << ": " << e.err;
    EXPECT_FALSE(std::filesystem::exists(dir.file("bad.obj"))) << bad;
  }
}

// The last line states the fit; a poor result gets one warning line, and with --require-fit exit
// code 5 after the output is written (the oracle is poor at --min-fit 1: its grid moves vertices).
TEST(MeshmosaicCli, FitIsStatedAndAPoorResultWarnsAndCanFail) {
  TempDir dir;
  const std::string spot = testing_util::data_path("spot.obj"), out = dir.file("out.obj");
  const RunResult good = run("meshmosaic " + spot + " " + out + " --oracle --require-fit", dir);
  ASSERT_EQ(good.exit_code, 0) << good.err;
  EXPECT_NE(good.err.find(", fit 1.00 (good; F1 1.00"), std::string::npos) << good.err;
  EXPECT_NE(good.err.find("0 of 5 patches poor, 0 fell back"), std::string::npos) << good.err;
  EXPECT_EQ(count(good.err, "warning"), 0u) << good.err;
  std::filesystem::remove(out);

  const std::string poor = "meshmosaic " + spot + " " + out + " --oracle --min-fit 1 --report " + dir.file("r.json");
  const RunResult warned = run(poor, dir);
  ASSERT_EQ(warned.exit_code, 0) << warned.err;
  EXPECT_EQ(count(warned.err, "meshmosaic: warning: the output fits the input poorly"), 1u) << warned.err;
  EXPECT_NE(warned.err.find("5 of 5 patches poor, 5 kept as generated"), std::string::npos) << warned.err;
  EXPECT_NE(warned.err.find("(poor; F1"), std::string::npos) << warned.err;
  const auto report = nlohmann::json::parse(testing_util::read_bytes(dir.file("r.json")));
  EXPECT_EQ(report["poor_patches"], 5);
  EXPECT_EQ(report["fit_words"], "poor");
  EXPECT_EQ(report["patches"][0]["attempts"], 3);  // resampled within --retries (2)
  std::filesystem::remove(out);

  const RunResult failed = run(poor + " --require-fit --quiet", dir);
  EXPECT_EQ(failed.exit_code, 5) << failed.err;
  EXPECT_EQ(failed.err, "");
  EXPECT_TRUE(std::filesystem::exists(out));

  for (const char* bad : {"--fallback bogus", "--min-fit 1.5", "--min-fit=-0.1", "--min-fit nan"}) {
    const RunResult e = run("meshmosaic " + spot + " " + dir.file("bad.obj") + " --oracle " + bad, dir);
    EXPECT_EQ(e.exit_code, 1) << bad << ": " << e.err;
    EXPECT_EQ(count(e.err, "meshmosaic: error: "), 1u) << bad << ": " << e.err;
    EXPECT_FALSE(std::filesystem::exists(dir.file("bad.obj"))) << bad;
  }
}

// $MESHMOSAIC_MODEL takes the place of the demo model, silently; a bad one is an error naming it.
TEST(MeshmosaicCli, ModelFromTheEnvironment) {
  TempDir dir;
  const std::string model = make_tiny_model(dir);
  ASSERT_FALSE(model.empty());
  const std::string spot = testing_util::data_path("spot.obj"), out = dir.file("a.obj");
  const std::string common = " --max-patch-tokens 60 --patch-faces 1500 --quiet --report " + dir.file("r.json");
  const RunResult r = run("meshmosaic " + spot + " " + out + common, dir, "MESHMOSAIC_MODEL=" + model);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.err, "");
  const auto report = nlohmann::json::parse(testing_util::read_bytes(dir.file("r.json")));
  EXPECT_NE(report["generator"].get<std::string>().find(model), std::string::npos);
  std::filesystem::remove(out);

  const std::string missing = dir.file("missing.mmw");
  const RunResult bad = run("meshmosaic " + spot + " " + out + common, dir, "MESHMOSAIC_MODEL=" + missing);
  EXPECT_EQ(bad.exit_code, 3) << bad.err;
  EXPECT_EQ(count_lines(bad.err), 1u) << bad.err;
  EXPECT_NE(bad.err.find(missing), std::string::npos) << bad.err;
  EXPECT_FALSE(std::filesystem::exists(out));
  // --model wins over the environment.
  const RunResult explicit_model = run("meshmosaic " + spot + " " + out + common + " --model " + model, dir,
                                       "MESHMOSAIC_MODEL=" + missing);
  EXPECT_EQ(explicit_model.exit_code, 0) << explicit_model.err;
}

// The demo model requantized by the user runs in its new dtype; a no-op or unknown dtype is a
// usage error that writes nothing.
TEST(WeightsCli, QuantizedDemoModelRuns) {
  TempDir dir;
  const std::string demo = std::string(MESHMOSAIC_SOURCE_DIR) + "/models/demo.mmw";
  const std::string q8 = dir.file("demo-q8.mmw"), out = dir.file("boat.obj");
  const RunResult same = run("meshmosaic-weights quantize " + demo + " " + q8 + " --dtype f16", dir);
  EXPECT_EQ(same.exit_code, 1) << same.err;
  EXPECT_EQ(count_lines(same.err), 1u) << same.err;
  EXPECT_NE(same.err.find("already stored as f16"), std::string::npos) << same.err;
  const RunResult unknown = run("meshmosaic-weights quantize " + demo + " " + q8 + " --dtype q4", dir);
  EXPECT_EQ(unknown.exit_code, 1) << unknown.err;
  EXPECT_FALSE(std::filesystem::exists(q8));

  ASSERT_EQ(run("meshmosaic-weights quantize " + demo + " " + q8 + " --dtype q8_0", dir).exit_code, 0);
  const RunResult again = run("meshmosaic-weights quantize " + q8 + " " + dir.file("x.mmw") + " --dtype q8_0", dir);
  EXPECT_EQ(again.exit_code, 1) << again.err;
  const RunResult info = run("meshmosaic-weights info --json " + q8, dir);
  ASSERT_EQ(info.exit_code, 0) << info.err;
  EXPECT_NE(info.out.find("\"q8_0\""), std::string::npos);
  const RunResult gen = run("meshmosaic --model " + q8 + " --quiet --max-patch-tokens 250 " +
                                testing_util::data_path("boat.obj") + " " + out, dir);
  EXPECT_EQ(gen.exit_code, 0) << gen.err;
  auto mesh = read_mesh(out);
  ASSERT_TRUE(mesh.ok()) << mesh.status().message();
  EXPECT_GT(mesh->n_faces(), 0u);
}

// --kv-type f16 runs the model with half-precision KV caches; other dtypes are usage errors.
TEST(MeshmosaicCli, KvCacheType) {
  TempDir dir;
  const std::string model = make_tiny_model(dir), out = dir.file("boat.obj");
  ASSERT_FALSE(model.empty());
  const std::string boat = testing_util::data_path("boat.obj");
  const RunResult bad = run("meshmosaic --model " + model + " --kv-type bf16 " + boat + " " + out, dir);
  EXPECT_EQ(bad.exit_code, 1) << bad.err;
  EXPECT_EQ(count_lines(bad.err), 1u) << bad.err;
  EXPECT_NE(bad.err.find("--kv-type"), std::string::npos) << bad.err;
  EXPECT_FALSE(std::filesystem::exists(out));
  // The tiny model's heads (8 values) cannot be q8_0 blocks: said before any work, naming the model.
  const RunResult narrow = run("meshmosaic --model " + model + " --kv-type q8_0 " + boat + " " + out, dir);
  EXPECT_EQ(narrow.exit_code, 1) << narrow.err;
  EXPECT_EQ(count_lines(narrow.err), 1u) << narrow.err;
  EXPECT_NE(narrow.err.find(model + ": a q8_0 KV cache needs a head size"), std::string::npos) << narrow.err;
  EXPECT_FALSE(std::filesystem::exists(out));
  const RunResult ok = run("meshmosaic --model " + model + " --kv-type f16 --quiet --max-patch-tokens 200 " + boat + " " + out, dir);
  EXPECT_EQ(ok.exit_code, 0) << ok.err;
  EXPECT_TRUE(std::filesystem::exists(out));
}

TEST(WeightsCli, ConvertErrorsLeaveNoFile) {
  TempDir dir;
  const std::string model = make_tiny_model(dir), out = dir.file("out.mmw");
  ASSERT_FALSE(model.empty());
  testing_util::write_bytes(dir.file("junk.mmw"), std::string(1000, 'x'));
  const RunResult bad_dtype = run("meshmosaic-weights convert " + model + " " + out + " --dtype f8", dir);
  EXPECT_EQ(bad_dtype.exit_code, 1) << bad_dtype.err;
  EXPECT_NE(bad_dtype.err.find("f8"), std::string::npos) << bad_dtype.err;
  const RunResult junk = run("meshmosaic-weights convert " + dir.file("junk.mmw") + " " + out + " --dtype f16", dir);
  EXPECT_EQ(junk.exit_code, 3) << junk.err;
  EXPECT_EQ(count_lines(junk.err), 1u) << junk.err;
  EXPECT_NE(junk.err.find("junk.mmw"), std::string::npos) << junk.err;
  EXPECT_FALSE(std::filesystem::exists(out));
  const RunResult ok = run("meshmosaic-weights convert " + model + " " + out + " --dtype f16", dir);
  EXPECT_EQ(ok.exit_code, 0) << ok.err;
  EXPECT_EQ(run("meshmosaic-weights verify -q " + out, dir).exit_code, 0);
}

TEST(BenchCli, QualityOfAnF16CopyAndErrors) {
  TempDir dir;
  const std::string model = make_tiny_model(dir), f16 = dir.file("f16.mmw");
  ASSERT_FALSE(model.empty());
  ASSERT_EQ(run("meshmosaic-weights convert " + model + " " + f16 + " --dtype f16", dir).exit_code, 0);
  const RunResult json = run("meshmosaic-bench --quality " + model + " --model " + f16 + " --mesh " +
                                 testing_util::data_path("boat.obj") + " --json",
                             dir);
  ASSERT_EQ(json.exit_code, 0) << json.err;
  const nlohmann::json j = nlohmann::json::parse(json.out);
  EXPECT_EQ(j.at("steps").get<int64_t>(), 190);  // the tiny preset's window 90 + 100
  EXPECT_EQ(j.at("token_source").get<std::string>(), "mesh");
  EXPECT_GT(j.at("mean_kl").get<double>(), 0.0);
  const RunResult table = run("meshmosaic-bench --quality " + model + " --model " + model + " --steps 20", dir);
  ASSERT_EQ(table.exit_code, 0) << table.err;
  EXPECT_NE(table.out.find("agreement 1.00000 (20 of 20 steps)"), std::string::npos) << table.out;

  const std::string small = dir.file("small.mmw");
  ASSERT_EQ(run("meshmosaic-weights random --preset small -q " + small, dir).exit_code, 0);
  struct Case {
    std::string args;
    int exit_code;
  };
  for (const Case& c : {Case{"--quality " + model + " --model " + small, 3},
                        Case{"--quality " + dir.file("missing.mmw") + " --model " + model, 3},
                        Case{"--quality " + model + " --model " + model + " --mesh " + dir.file("missing.obj"), 2},
                        Case{"--model " + model + " --mesh " + testing_util::data_path("boat.obj"), 1},
                        Case{"--quality " + model + " --model " + model + " --prefill-tokens 9", 1}}) {
    const RunResult r = run("meshmosaic-bench " + c.args, dir);
    EXPECT_EQ(r.exit_code, c.exit_code) << c.args << ": " << r.err;
    EXPECT_EQ(count_lines(r.err), 1u) << r.err;
    EXPECT_EQ(r.err.rfind("meshmosaic-bench: error: ", 0), 0u) << r.err;
    EXPECT_EQ(r.out, "");
  }
}

TEST(TrainsetCli, SegmentationsOracleBoundaryAndErrors) {
  TempDir dir;
  const std::string boat = testing_util::data_path("boat.obj"), out = dir.file("set.bin");
  const std::string common = "meshmosaic-trainset " + boat + " --points 16 --patch-faces 40 -q --out ";
  for (const char* extra : {"", " --segment auto", " --segment auto --oracle-boundary"}) {
    const RunResult r = run(common + dir.file("ok.bin") + extra, dir);
    EXPECT_EQ(r.exit_code, 0) << extra << ": " << r.err;
    EXPECT_GT(testing_util::read_bytes(dir.file("ok.bin")).size(), 32u) << extra;
  }
  for (const char* bad : {" --segment labels:x.txt", " --segment sideways"}) {
    const RunResult r = run(common + out + bad, dir);
    EXPECT_EQ(r.exit_code, 1) << bad << ": " << r.err;
    EXPECT_EQ(count_lines(r.err), 1u) << bad << ": " << r.err;
    EXPECT_NE(r.err.find("segment"), std::string::npos) << bad << ": " << r.err;
    EXPECT_FALSE(std::filesystem::exists(out)) << bad;
  }
}

struct CliCase {
  const char* name;
  std::string args;     // after "meshmosaic "
  int exit_code;
  const char* fragment;
};

// Two runs writing the same output and report at the same time: both succeed, the output is
// the whole of one run's mesh and no temporary file is left.
TEST(MeshmosaicCli, TwoRunsWritingOneOutput) {
  TempDir dir;
  const std::string spot = testing_util::data_path("spot.obj"), out = dir.file("out.ply"), report = dir.file("r.json");
  const std::string runs[2] = {"meshmosaic --oracle --quiet --segment none " + spot,
                               "meshmosaic --oracle --quiet --segment random --patch-faces 500 " + spot};
  std::string alone[2];
  for (int i = 0; i < 2; ++i) {
    const std::string path = dir.file("alone" + std::to_string(i) + ".ply");
    ASSERT_EQ(run(runs[i] + " " + path, dir).exit_code, 0);
    alone[i] = testing_util::read_bytes(path);
  }
  ASSERT_NE(alone[0], alone[1]);
  for (int round = 0; round < 8; ++round) {
    std::string both = "(";
    for (int i = 0; i < 2; ++i) {
      both += std::string(MM_BINARY_DIR) + "/" + runs[i] + " " + out + " --report " + report + " 2>> " + dir.file("err.txt") +
              "; echo $? > " + dir.file("rc" + std::to_string(i)) + ") & (";
    }
    both += "true); wait";
    ASSERT_EQ(std::system(both.c_str()), 0);
    for (int i = 0; i < 2; ++i) EXPECT_EQ(testing_util::read_bytes(dir.file("rc" + std::to_string(i))), "0\n") << round;
    const std::string got = testing_util::read_bytes(out);
    EXPECT_TRUE(got == alone[0] || got == alone[1]) << round << ": " << got.size() << " bytes";
    EXPECT_TRUE(nlohmann::json::parse(testing_util::read_bytes(report), nullptr, false).is_object()) << round;
  }
  EXPECT_EQ(testing_util::read_bytes(dir.file("err.txt")), "");
  for (const auto& e : std::filesystem::directory_iterator(dir.file(""))) {
    EXPECT_NE(e.path().filename().string()[0], '.') << e.path();
  }
}

TEST(MeshmosaicCli, BadInputAndUsageGetOneLineErrorsAndNoOutput) {
  TempDir dir;
  testing_util::write_bytes(dir.file("empty.obj"), "");
  testing_util::write_bytes(dir.file("junk.stl"), std::string(300, 'x'));
  testing_util::write_bytes(dir.file("nan.obj"), "v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  const std::string spot = testing_util::data_path("spot.obj");
  const std::string out = dir.file("out.obj");
  testing_util::write_bytes(dir.file("junk.mmw"), std::string(1000, 'x'));
  const std::string o = " --oracle";
  const std::vector<CliCase> cases = {
      {"no_arguments", "", 1, "required"},
      {"unknown_option", spot + " " + out + " --frobnicate", 1, "frobnicate"},
      {"bad_threads", spot + " " + out + " --threads many" + o, 1, "threads"},
      {"model_and_oracle", spot + " " + out + " --model x.mmw" + o, 1, "exclude"},
      {"missing_model", spot + " " + out + " --model " + dir.file("missing.mmw"), 3, "missing.mmw"},
      {"junk_model", spot + " " + out + " --model " + dir.file("junk.mmw"), 3, "junk.mmw"},
      {"missing_input", dir.file("missing.obj") + " " + out + o, 2, "no such file"},
      {"unknown_input_extension", dir.file("in.abc") + " " + out + o, 2, "unknown mesh extension"},
      {"unknown_output_extension", spot + " " + dir.file("out.abc") + o, 2, "unknown mesh extension"},
      {"point_cloud_output", spot + " " + dir.file("out.xyz") + o, 2, "holds point clouds, which are read, not written"},
      {"output_dir_missing", spot + " " + dir.file("nodir/out.obj") + o, 2, "output directory does not exist"},
      {"empty_input", dir.file("empty.obj") + " " + out + o, 2, "empty file"},
      {"garbage_input", dir.file("junk.stl") + " " + out + o, 2, "junk.stl"},
      {"nan_input", dir.file("nan.obj") + " " + out + o, 2, "NaN"},
      {"bad_segment", spot + " " + out + o + " --segment sideways", 1, "segment"},
      {"bad_temperature", spot + " " + out + o + " --temperature -1", 1, "temperature"},
  };
  for (const CliCase& c : cases) {
    const RunResult r = run("meshmosaic " + c.args, dir);
    EXPECT_EQ(r.exit_code, c.exit_code) << c.name << ": " << r.err;
    EXPECT_EQ(count_lines(r.err), 1u) << c.name << ": " << r.err;
    EXPECT_EQ(r.err.rfind("meshmosaic: error: ", 0), 0u) << c.name << ": " << r.err;
    EXPECT_NE(r.err.find(c.fragment), std::string::npos) << c.name << ": " << r.err;
    EXPECT_FALSE(std::filesystem::exists(out)) << c.name;
  }
}

// meshmosaic-bench --replay: the whole pipeline on the oracle's tokens, one JSON object or a table.
TEST(BenchCli, ReplayJsonTableAndFile) {
  TempDir dir;
  const std::string model = make_tiny_model(dir);
  ASSERT_FALSE(model.empty());
  const std::string common = "meshmosaic-bench --replay " + testing_util::data_path("boat.obj") + " --model " + model +
                             " --threads 1";
  const RunResult r = run(common + " --json --json-out " + dir.file("r.json"), dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.err, "");
  EXPECT_EQ(count_lines(r.out), 1u);
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(testing_util::read_bytes(dir.file("r.json")), r.out);
  EXPECT_EQ(j["output_faces"].get<int>(), 156);  // the oracle gives back the closed boat
  EXPECT_EQ(j["threads"].get<int>(), 1);
  EXPECT_GT(j["tokens"]["generated"].get<int64_t>(), 0);
  EXPECT_EQ(j["tokens"]["decode_steps"], j["tokens"]["generated"]);  // every patch ends with EOS
  EXPECT_EQ(j["tokens"]["prompt"].get<int64_t>(), j["patches"].get<int64_t>());  // [BOS] per patch
  EXPECT_GT(j["dtypes"]["f32"]["tensors"].get<int>(), 0);
  EXPECT_GT(j["peak_rss_bytes"].get<int64_t>(), 0);
  double sum = 0;
  for (const auto& [name, seconds] : j["seconds"].items()) {
    EXPECT_GE(seconds.get<double>(), -1e-9) << name;
    if (name != "total") sum += seconds.get<double>();
  }
  EXPECT_NEAR(sum, j["seconds"]["total"].get<double>(), 1e-6);
  EXPECT_EQ(j["kv_dtype"], "f32");
  // An f16 KV cache: the same oracle tokens, so the same mesh.
  const RunResult half = run(common + " --json --kv-type f16", dir);
  ASSERT_EQ(half.exit_code, 0) << half.err;
  const auto jh = nlohmann::json::parse(half.out);
  EXPECT_EQ(jh["kv_dtype"], "f16");
  EXPECT_EQ(jh["output_faces"], j["output_faces"]);

  const RunResult table = run(common, dir);
  ASSERT_EQ(table.exit_code, 0) << table.err;
  for (const char* what : {"segmentation", "prepare", "encoder", "prefill", "decoding", "assembly", "total",
                           "faces per minute", "tokens/s", "peak RSS", "f32"})
    EXPECT_NE(table.out.find(what), std::string::npos) << what << "\n" << table.out;
}

TEST(BenchCli, ReplayErrorsAreOneLineWithTheirExitCode) {
  TempDir dir;
  const std::string model = make_tiny_model(dir);
  ASSERT_FALSE(model.empty());
  const std::string boat = testing_util::data_path("boat.obj");
  testing_util::write_bytes(dir.file("empty.obj"), "");
  testing_util::write_bytes(dir.file("points.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\n");
  testing_util::write_bytes(dir.file("nan.obj"), "v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  testing_util::write_bytes(dir.file("junk.mmw"), std::string(1000, 'x'));
  const std::string m = " --model " + model;
  const std::vector<CliCase> cases = {
      {"missing_mesh", "--replay " + dir.file("missing.obj") + m, 2, "missing.obj"},
      {"empty_mesh", "--replay " + dir.file("empty.obj") + m, 2, "empty.obj"},
      {"mesh_without_faces", "--replay " + dir.file("points.obj") + m, 2, "points.obj"},
      {"nan_mesh", "--replay " + dir.file("nan.obj") + m, 2, "nan.obj"},
      {"missing_model", "--replay " + boat + " --model " + dir.file("missing.mmw"), 3, "missing.mmw"},
      {"junk_model", "--replay " + boat + " --model " + dir.file("junk.mmw"), 3, "junk.mmw"},
      {"json_out_dir_missing", "--replay " + boat + m + " --json-out " + dir.file("no/r.json"), 2, "r.json"},
      {"replay_and_steps", "--replay " + boat + m + " --steps 9", 1, "--steps"},
      {"replay_and_points", "--replay " + boat + m + " --points 64", 1, "--points"},
      {"replay_and_no_full_window", "--replay " + boat + m + " --no-full-window", 1, "--no-full-window"},
      {"json_out_without_replay", m + " --json-out " + dir.file("r.json"), 1, "--replay"},
      {"replay_without_model", "--replay " + boat, 1, "--model"},
      {"replay_and_quality", "--replay " + boat + m + " --quality " + model, 1, "--quality"},
      {"bad_kv_type", "--replay " + boat + m + " --kv-type bf16", 1, "--kv-type"},
  };
  for (const CliCase& c : cases) {
    const RunResult r = run("meshmosaic-bench " + c.args, dir);
    EXPECT_EQ(r.exit_code, c.exit_code) << c.name << ": " << r.err;
    EXPECT_EQ(count_lines(r.err), 1u) << c.name << ": " << r.err;
    EXPECT_EQ(r.err.rfind("meshmosaic-bench: error: ", 0), 0u) << c.name << ": " << r.err;
    EXPECT_NE(r.err.find(c.fragment), std::string::npos) << c.name << ": " << r.err;
    EXPECT_EQ(r.out, "") << c.name;
    EXPECT_FALSE(std::filesystem::exists(dir.file("r.json"))) << c.name;
  }
}


// Ctrl-C in the middle of a large run (spot subdivided to 375K faces, patches from a labels file
// so that the run reaches its patches quickly even in sanitizer builds): exit 130, one line, and
// nothing written, not even a temporary.
TEST(MeshmosaicCli, InterruptOfALargeRunWritesNothing) {
  TempDir dir;
  auto spot = read_mesh(testing_util::data_path("spot.obj"));
  ASSERT_TRUE(spot.ok());
  Mesh big = *spot;
  for (int i = 0; i < 3; ++i) big = test_shapes::subdivide(big);
  ASSERT_EQ(big.n_faces(), 374784u);
  const std::string input = dir.file("big.ply"), labels = dir.file("labels.txt");
  ASSERT_TRUE(write_mesh(input, big).ok());
  std::string label_text;
  for (size_t f = 0; f < big.n_faces(); ++f) label_text += std::to_string(f / 2000) + "\n";
  testing_util::write_bytes(labels, label_text);

  const std::string err = dir.file("stderr.txt");
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    std::freopen(err.c_str(), "w", stderr);
    std::freopen("/dev/null", "w", stdout);
    const std::string tool = std::string(MM_BINARY_DIR) + "/meshmosaic", segment = "labels:" + labels,
                      output = dir.file("out.ply"), report = dir.file("report.json");
    execl(tool.c_str(), tool.c_str(), "--oracle", "--segment", segment.c_str(), "--report", report.c_str(),
          input.c_str(), output.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  // Interrupt once the first patches are out (a line per patch: stderr is not a terminal).
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::minutes(5);
  while (testing_util::read_bytes(err).find("patch 3/") == std::string::npos &&
         std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  kill(pid, SIGINT);
  int status = 0;
  waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 130);
  const std::string messages = testing_util::read_bytes(err);
  ASSERT_NE(messages.find("patch 3/"), std::string::npos) << "the run never reached its patches";
  EXPECT_NE(messages.find("meshmosaic: error: interrupted"), std::string::npos) << messages;
  std::vector<std::string> left;
  for (const auto& entry : std::filesystem::directory_iterator(std::filesystem::path(input).parent_path()))
    left.push_back(entry.path().filename().string());
  std::sort(left.begin(), left.end());
  EXPECT_EQ(left, (std::vector<std::string>{"big.ply", "labels.txt", "stderr.txt"}));
}

}  // namespace
}  // namespace mm
