// The apps as a user runs them: exit codes, one-line errors, no partial output.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>

#include "../mesh/test_util.h"
#include "meshmosaic/mesh/io.h"

namespace mm {
namespace {

using testing_util::TempDir;

struct RunResult {
  int exit_code = -1;
  std::string out, err;
};

RunResult run(const std::string& args, const TempDir& dir) {
  const std::string out = dir.file("stdout.txt"), err = dir.file("stderr.txt");
  const std::string cmd = std::string(MM_BINARY_DIR) + "/" + args + " > " + out + " 2> " + err + " < /dev/null";
  const int status = std::system(cmd.c_str());
  RunResult r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = testing_util::read_bytes(out);
  r.err = testing_util::read_bytes(err);
  return r;
}

size_t count_lines(const std::string& s) { return std::count(s.begin(), s.end(), '\n'); }

TEST(MeshmosaicCli, PassThroughKeepsTheMeshThroughPlyAndBack) {
  TempDir dir;
  const std::string ply = dir.file("spot.ply"), obj = dir.file("spot.obj");
  ASSERT_EQ(run("meshmosaic " + testing_util::data_path("spot.obj") + " " + ply, dir).exit_code, 0);
  const RunResult back = run("meshmosaic --quiet " + ply + " " + obj, dir);
  ASSERT_EQ(back.exit_code, 0);
  EXPECT_EQ(back.err, "");
  auto original = read_mesh(testing_util::data_path("spot.obj"));
  auto result = read_mesh(obj);
  ASSERT_TRUE(original.ok() && result.ok());
  EXPECT_EQ(result->faces, original->faces);
  EXPECT_EQ(result->vertices, original->vertices);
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

struct CliCase {
  const char* name;
  std::string args;     // after "meshmosaic "
  int exit_code;
  const char* fragment;
};

TEST(MeshmosaicCli, BadInputAndUsageGetOneLineErrorsAndNoOutput) {
  TempDir dir;
  testing_util::write_bytes(dir.file("empty.obj"), "");
  testing_util::write_bytes(dir.file("junk.stl"), std::string(300, 'x'));
  testing_util::write_bytes(dir.file("nan.obj"), "v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  const std::string spot = testing_util::data_path("spot.obj");
  const std::string out = dir.file("out.obj");
  const std::vector<CliCase> cases = {
      {"no_arguments", "", 1, "required"},
      {"unknown_option", spot + " " + out + " --frobnicate", 1, "frobnicate"},
      {"bad_threads", spot + " " + out + " --threads many", 1, "threads"},
      {"missing_input", dir.file("missing.obj") + " " + out, 2, "no such file"},
      {"unknown_input_extension", dir.file("in.xyz") + " " + out, 2, "unknown mesh extension"},
      {"unknown_output_extension", spot + " " + dir.file("out.xyz"), 2, "unknown mesh extension"},
      {"output_dir_missing", spot + " " + dir.file("nodir/out.obj"), 2, "output directory does not exist"},
      {"empty_input", dir.file("empty.obj") + " " + out, 2, "empty file"},
      {"garbage_input", dir.file("junk.stl") + " " + out, 2, "junk.stl"},
      {"nan_input", dir.file("nan.obj") + " " + out, 2, "NaN"},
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

}  // namespace
}  // namespace mm
