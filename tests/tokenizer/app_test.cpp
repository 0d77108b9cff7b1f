// meshmosaic-tokenize as a user runs it: output, exit codes, one-line errors, no partial files.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include <nlohmann/json.hpp>

#include "meshmosaic/mesh/io.h"
#include "meshmosaic/tokenizer/tokenizer.h"

namespace mm {
namespace {

namespace fs = std::filesystem;

std::string data(const std::string& name) { return std::string(MM_TEST_DATA_DIR) + "/" + name; }

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

void spit(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary);
  out << bytes;
}

class TokenizeApp : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() / ("mm_tokenize_" + std::string(info->name()) + "_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string file(const std::string& name) const { return (dir_ / name).string(); }

  struct Run {
    int exit_code = -1;
    std::string out, err;
  };
  Run run(const std::string& args) const {
    const std::string out = (dir_ / "stdout.txt").string(), err = (dir_ / "stderr.txt").string();
    const std::string cmd = std::string(MM_BINARY_DIR) + "/meshmosaic-tokenize " + args + " > " + out + " 2> " +
                            err + " < /dev/null";
    const int status = std::system(cmd.c_str());
    Run r;
    r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    r.out = slurp(out);
    r.err = slurp(err);
    fs::remove(out);
    fs::remove(err);
    return r;
  }
  // Files in the work directory other than the given ones.
  size_t n_files() const {
    return static_cast<size_t>(std::distance(fs::directory_iterator(dir_), fs::directory_iterator()));
  }

  fs::path dir_;
};

TEST_F(TokenizeApp, PrintsDeepMeshTokensForEveryTestMesh) {
  for (const char* name : {"boat", "bunny", "spot", "spot_quads", "suzanne", "teapot"}) {
    const Run r = run(data(std::string(name) + ".obj"));
    ASSERT_EQ(r.exit_code, 0) << name << ": " << r.err;
    EXPECT_EQ(r.err, "");
    EXPECT_EQ(r.out, slurp(data(std::string("golden/") + name + ".tokens"))) << name;
  }
}

TEST_F(TokenizeApp, OutFileAndStats) {
  const std::string out = file("boat.tokens");
  Run r = run(data("boat.obj") + " --out " + out);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.out, "");
  EXPECT_EQ(slurp(out), slurp(data("golden/boat.tokens")));

  r = run(data("boat.obj") + " --stats");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["faces"], 156);
  EXPECT_EQ(j["tokens"], 613);
  EXPECT_EQ(j["fans"], 33);
  EXPECT_GT(j["vertices"].get<int>(), 0);
  EXPECT_DOUBLE_EQ(j["tokens_per_face"].get<double>(), 613.0 / 156.0);
}

TEST_F(TokenizeApp, NoPreprocessKeepsTheMeshOrder) {
  // The strip of A.13 at cell centres, in its own vertex and face order.
  const std::string obj = file("strip.obj");
  std::string text;
  for (const GridCoord& k : std::vector<GridCoord>{{10, 10, 10}, {200, 10, 10}, {10, 200, 10}, {200, 200, 10},
                                                   {400, 100, 300}}) {
    const Vec3 p = undiscretize(k);
    char line[128];
    std::snprintf(line, sizeof(line), "v %.17g %.17g %.17g\n", p.x(), p.y(), p.z());
    text += line;
  }
  text += "f 1 2 3\nf 2 4 3\nf 3 4 5\n";
  spit(obj, text);
  const Run r = run(obj + " --no-preprocess");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.out, "4 96 3274 0 64 3306 16 320 2794 20 352 2762 50 178 652\n");
}

TEST_F(TokenizeApp, DecodeWritesTheMeshAndHandlesFraming) {
  const std::string tokens = file("spot.tokens"), framed = file("framed.tokens"), mesh = file("spot.ply");
  fs::copy_file(data("golden/spot.tokens"), tokens);
  spit(framed, "4736 " + slurp(tokens) + " 4737 1 2 3\n");
  Run r = run("--decode " + framed + " " + mesh + " --stats");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["faces"], 5856);
  EXPECT_EQ(j["decoded_faces"], 5856);
  EXPECT_EQ(j["had_bos"], true);
  EXPECT_EQ(j["terminated"], true);
  EXPECT_EQ(j["ignored_tokens"], 0);
  auto decoded = read_mesh(mesh);
  ASSERT_TRUE(decoded.ok()) << decoded.status().message();
  EXPECT_EQ(decoded->faces.size(), 5856u);
  auto original = read_mesh(data("spot.obj"));
  ASSERT_TRUE(original.ok());
  EXPECT_EQ(decoded->vertices.size(), original->vertices.size());

  // Raw soup and swapped frame.
  r = run("--decode " + tokens + " " + file("soup.obj") + " --no-postprocess --swap-xz");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  ReadOptions unwelded;
  unwelded.weld_exact_duplicates = false;
  auto soup = read_mesh(file("soup.obj"), unwelded);
  ASSERT_TRUE(soup.ok());
  EXPECT_EQ(soup->vertices.size(), 3u * 5856u);
}

TEST_F(TokenizeApp, MalformedStreamsDecodeWhatTheyCan) {
  const std::string t = file("bad.tokens");
  spit(t, "4736 0 64 600 601 4736 602 9999 4672");  // mid-stream BOS; 9999 >= EOS ends the stream
  Run r = run("--decode " + t + " " + file("out.obj") + " --stats");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["decoded_faces"], 1);
  EXPECT_EQ(j["ignored_tokens"], 1);
  EXPECT_EQ(j["terminated"], true);

  spit(t, "0 600");  // one vertex: nothing to write
  r = run("--decode " + t + " " + file("none.obj"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("no face can be decoded"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(file("none.obj")));
}

TEST_F(TokenizeApp, ErrorsAreOneLineWithTheDocumentedCode) {
  spit(file("letters.tokens"), "1 2 three\n");
  spit(file("empty.obj"), "");
  struct Case {
    std::string args;
    int code;
    const char* fragment;
  };
  const std::vector<Case> cases = {
      {"", 1, "required"},
      {"--frobnicate", 1, "frobnicate"},
      {file("missing.obj"), 2, "missing.obj"},
      {file("empty.obj"), 2, "empty.obj"},
      {data("boat.obj") + " --out " + file("nodir/x.tokens"), 2, "does not exist"},
      {"--decode " + file("letters.tokens") + " " + file("x.obj"), 2, "not an integer: 'three'"},
      {"--decode " + file("missing.tokens") + " " + file("x.obj"), 2, "missing.tokens"},
      {"--decode " + data("golden/boat.tokens") + " " + file("x.abc"), 2, "extension"},
      {"--decode " + data("golden/boat.tokens"), 1, "--decode"},
      {data("boat.obj") + " --decode " + data("golden/boat.tokens") + " " + file("x.obj"), 1, "not both"},
      {data("boat.obj") + " --swap-xz", 1, "--decode only"},
  };
  const size_t before = n_files();
  for (const Case& c : cases) {
    const Run r = run(c.args);
    EXPECT_EQ(r.exit_code, c.code) << c.args << ": " << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << c.args << ": " << r.err;
    EXPECT_EQ(r.err.rfind("meshmosaic-tokenize: error: ", 0), 0u) << r.err;
    EXPECT_NE(r.err.find(c.fragment), std::string::npos) << c.args << ": " << r.err;
    EXPECT_EQ(r.out, "") << c.args;
  }
  EXPECT_EQ(n_files(), before);  // no partial outputs
}

}  // namespace
}  // namespace mm
