// Token files: parsing, formatting, errors, atomic writes.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <limits>
#include <unistd.h>

#include "meshmosaic/tokenizer/token_io.h"

namespace mm {
namespace {

TEST(TokenIo, ParsesWhitespaceSeparatedIntegers) {
  auto t = parse_tokens(" 4736 0\t64\n3852\r\n-5 +7 \n", "x");
  ASSERT_TRUE(t.ok());
  EXPECT_EQ(*t, (std::vector<Token>{4736, 0, 64, 3852, -5, 7}));
  auto empty = parse_tokens(" \n\n", "x");
  ASSERT_TRUE(empty.ok());
  EXPECT_TRUE(empty->empty());
}

TEST(TokenIo, SaturatesHugeValues) {
  auto t = parse_tokens("99999999999999999999999 -99999999999999999999 2147483648", "x");
  ASSERT_TRUE(t.ok());
  EXPECT_EQ(*t, (std::vector<Token>{std::numeric_limits<Token>::max(), std::numeric_limits<Token>::min(),
                                    std::numeric_limits<Token>::max()}));
}

TEST(TokenIo, RejectsNonIntegersWithPosition) {
  for (const char* text : {"1 2 x", "1 2\n1.5", "12a", "-", "+", "0x10", "1,2", "nan"}) {
    auto t = parse_tokens(text, "f.tokens");
    ASSERT_FALSE(t.ok()) << text;
    EXPECT_EQ(t.status().code(), ErrorCode::bad_input);
    EXPECT_EQ(t.status().message().rfind("f.tokens: line ", 0), 0u) << t.status().message();
  }
  auto t = parse_tokens("1 2\n3 4\n5 oops", "f");
  ASSERT_FALSE(t.ok());
  EXPECT_EQ(t.status().message(), "f: line 3: token 5 is not an integer: 'oops'");
  // Control bytes are shown escaped, as every reader quotes file content.
  auto esc = parse_tokens(std::string("1 \x1b[2J\x00", 7), "f");
  ASSERT_FALSE(esc.ok());
  EXPECT_EQ(esc.status().message(), "f: line 1: token 1 is not an integer: '\\x1b[2J\\x00'");
}

TEST(TokenIo, FormatsOneLine) {
  EXPECT_EQ(format_tokens(std::vector<Token>{1, 22, 333}), "1 22 333\n");
  EXPECT_EQ(format_tokens(std::vector<Token>{}), "\n");
}

TEST(TokenIo, WritesAtomicallyAndReadsBack) {
  const auto dir = std::filesystem::temp_directory_path() / ("mm_token_io_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string path = (dir / "a.tokens").string();
  ASSERT_TRUE(write_tokens(path, std::vector<Token>{5, 6, 7}).ok());
  auto back = read_tokens(path);
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(*back, (std::vector<Token>{5, 6, 7}));
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir), std::filesystem::directory_iterator()), 1);
  const Status missing_dir = write_tokens((dir / "no" / "b.tokens").string(), std::vector<Token>{1});
  EXPECT_EQ(missing_dir.code(), ErrorCode::bad_input);
  EXPECT_EQ(write_tokens(dir.string(), std::vector<Token>{1}).code(), ErrorCode::bad_input);
  EXPECT_EQ(read_tokens((dir / "missing.tokens").string()).status().code(), ErrorCode::bad_input);
  EXPECT_EQ(read_tokens(dir.string()).status().code(), ErrorCode::bad_input);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace mm
