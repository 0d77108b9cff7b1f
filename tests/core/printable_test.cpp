#include "meshmosaic/core/printable.h"

#include <gtest/gtest.h>

#include <string>

namespace mm {
namespace {

using namespace std::string_literals;

TEST(Printable, KeepsPrintableAsciiAndEscapesEveryOtherByte) {
  EXPECT_EQ(printable("vertex 1.5 -2"), "vertex 1.5 -2");
  EXPECT_EQ(printable("\x1b[2J"), "\\x1b[2J");
  EXPECT_EQ(printable("a\x00z"s), "a\\x00z");  // a NUL no longer cuts the message
  EXPECT_EQ(printable("a\nb\rc\td\x7f"), "a\\x0ab\\x0dc\\x09d\\x7f");
  EXPECT_EQ(printable("\xc3\xa9\x9b"), "\\xc3\\xa9\\x9b");  // non-ASCII, and the 8-bit CSI
  EXPECT_EQ(printable("back\\slash"), "back\\x5cslash");  // so that "\x1b" in a file stays distinct
  std::string all;
  for (int b = 0; b < 256; ++b) all += static_cast<char>(b);
  for (const char c : printable(all, all.size())) {
    EXPECT_GE(static_cast<unsigned char>(c), 0x20);
    EXPECT_LT(static_cast<unsigned char>(c), 0x7f);
  }
}

TEST(Printable, CutsLongInput) {
  EXPECT_EQ(printable(std::string(100, 'x'), 4), "xxxx...");
  EXPECT_EQ(printable("abcd", 4), "abcd");
  EXPECT_EQ(printable(std::string(100, 'x')).size(), 64u + 3u);
}

}  // namespace
}  // namespace mm
