// The labels file is read from the user's disk: what it quotes back must not drive the terminal.
#include <gtest/gtest.h>

#include <string>

#include "../mesh/test_util.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/mesh/preprocess.h"
#include "meshmosaic/pipeline/segment.h"

namespace mm {
namespace {

using namespace std::string_literals;

TEST(LabelsFile, QuotedBytesAreEscaped) {
  testing_util::TempDir dir;
  auto mesh = read_mesh(testing_util::data_path("boat.obj"));
  ASSERT_TRUE(mesh.ok());
  Mesh clean = *mesh;
  clean_mesh(clean);
  testing_util::write_bytes(dir.file("esc.txt"), "1\n\x1b]0;owned\x07\x00x\n"s);
  SegmentOptions options;
  options.mode = SegmentMode::labels;
  options.labels_path = dir.file("esc.txt");
  auto seg = segment_mesh(clean, options);
  ASSERT_FALSE(seg.ok());
  EXPECT_EQ(seg.status().code(), ErrorCode::bad_input);
  EXPECT_EQ(seg.status().message(),
            dir.file("esc.txt") + ": line 2: '\\x1b]0;owned\\x07\\x00x' is not a non-negative integer label");
}

}  // namespace
}  // namespace mm
