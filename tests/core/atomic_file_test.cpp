// AtomicFile: whole content or nothing, no temporary left behind, concurrent writers.
#include "meshmosaic/core/atomic_file.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "../mesh/test_util.h"

namespace mm {
namespace {

namespace fs = std::filesystem;
using testing_util::read_bytes;
using testing_util::TempDir;
using testing_util::write_bytes;

std::vector<std::string> list_dir(const std::string& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

// Distinct, recognisable content: `size` bytes, all derived from `id`.
std::string content(int id, size_t size) {
  std::string s(size, '\0');
  for (size_t i = 0; i < size; ++i) s[i] = static_cast<char>('A' + (id * 7 + i % 13) % 26);
  return s;
}

void expect_one_line_naming(const Status& s, const std::string& path, const std::string& what) {
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find(path), std::string::npos) << s.message();
  EXPECT_NE(s.message().find(what), std::string::npos) << s.message();
  EXPECT_EQ(s.message().find('\n'), std::string::npos) << s.message();
}

TEST(AtomicFile, CommitWritesTheWholeContent) {
  TempDir dir;
  const std::string path = dir.file("out.bin");
  const std::string big = content(1, 3 << 20);
  ASSERT_TRUE(write_file_atomically(path, big).ok());
  EXPECT_EQ(read_bytes(path), big);
  ASSERT_TRUE(write_file_atomically(path, "short").ok());  // replaces, never appends or keeps a tail
  EXPECT_EQ(read_bytes(path), "short");
  ASSERT_TRUE(write_file_atomically(path, "").ok());
  EXPECT_TRUE(fs::exists(path));
  EXPECT_EQ(fs::file_size(path), 0u);
  EXPECT_EQ(list_dir(dir.file("")), std::vector<std::string>{"out.bin"});
}

TEST(AtomicFile, TemporaryIsHiddenBesideTheTargetUntilCommit) {
  TempDir dir;
  const std::string path = dir.file("mesh.obj");
  auto file = AtomicFile::open(path);
  ASSERT_TRUE(file.ok()) << file.status().message();
  ASSERT_TRUE(file->is_open());
  ASSERT_TRUE(file->write("abcdefgh").ok());
  // Streamed writers may seek back through the stream to patch a header.
  ASSERT_EQ(std::fseek(file->stream(), 2, SEEK_SET), 0);
  ASSERT_TRUE(file->write("XY").ok());
  const std::vector<std::string> names = list_dir(dir.file(""));
  ASSERT_EQ(names.size(), 1u);
  const std::string& temp = names[0];
  EXPECT_EQ(temp.rfind(".mesh.obj.", 0), 0u) << temp;
  EXPECT_EQ(temp.substr(temp.size() - 4), ".tmp") << temp;
  EXPECT_EQ(fs::path(file->temp_path()).filename().string(), temp);
  EXPECT_FALSE(fs::exists(path));

  ASSERT_TRUE(file->commit().ok());
  EXPECT_FALSE(file->is_open());
  EXPECT_EQ(read_bytes(path), "abXYefgh");
  EXPECT_EQ(list_dir(dir.file("")), std::vector<std::string>{"mesh.obj"});
  // Committed or failed, it is closed: a second commit is an error, not a second rename.
  EXPECT_FALSE(file->commit().ok());
  EXPECT_FALSE(file->write("z").ok());
}

TEST(AtomicFile, AbandonedFileLeavesNothingAndTheTargetUntouched) {
  TempDir dir;
  const std::string fresh = dir.file("fresh.txt"), existing = dir.file("existing.txt");
  write_bytes(existing, "old content");
  {
    auto a = AtomicFile::open(fresh);
    auto b = AtomicFile::open(existing);
    ASSERT_TRUE(a.ok() && b.ok());
    ASSERT_TRUE(a->write(content(2, 100000)).ok());
    ASSERT_TRUE(b->write(content(3, 100000)).ok());
    EXPECT_EQ(list_dir(dir.file("")).size(), 3u);
  }
  EXPECT_EQ(list_dir(dir.file("")), std::vector<std::string>{"existing.txt"});
  EXPECT_EQ(read_bytes(existing), "old content");
}

TEST(AtomicFile, MovesCarryTheTemporary) {
  TempDir dir;
  const std::string path = dir.file("m.txt");
  auto opened = AtomicFile::open(path);
  ASSERT_TRUE(opened.ok());
  AtomicFile a = std::move(opened).value();
  AtomicFile b(std::move(a));
  EXPECT_FALSE(a.is_open());
  ASSERT_TRUE(b.write("moved").ok());
  auto other = AtomicFile::open(dir.file("other.txt"));
  ASSERT_TRUE(other.ok());
  b = std::move(other).value();  // discards b's own temporary
  EXPECT_EQ(list_dir(dir.file("")).size(), 1u);
  ASSERT_TRUE(b.write("other").ok());
  ASSERT_TRUE(b.commit().ok());
  EXPECT_EQ(list_dir(dir.file("")), std::vector<std::string>{"other.txt"});
  EXPECT_FALSE(AtomicFile().is_open());
}

TEST(AtomicFile, NewFilesGetTheUmaskPermissions) {
  TempDir dir;
  const mode_t saved = ::umask(027);
  const Status s1 = write_file_atomically(dir.file("a"), "x");
  ::umask(0);
  const Status s2 = write_file_atomically(dir.file("b"), "x");
  ::umask(saved);
  ASSERT_TRUE(s1.ok() && s2.ok());
  EXPECT_EQ(fs::status(dir.file("a")).permissions(), static_cast<fs::perms>(0640));
  EXPECT_EQ(fs::status(dir.file("b")).permissions(), static_cast<fs::perms>(0666));
}

TEST(AtomicFile, RelativeAndLongNames) {
  TempDir dir;
  const fs::path saved = fs::current_path();
  fs::current_path(dir.file(""));
  const Status relative = write_file_atomically("plain.txt", "here");
  fs::current_path(saved);
  ASSERT_TRUE(relative.ok()) << relative.message();
  EXPECT_EQ(read_bytes(dir.file("plain.txt")), "here");
  // A name near NAME_MAX still gets a temporary that fits.
  const std::string long_name = dir.file(std::string(250, 'n'));
  ASSERT_TRUE(write_file_atomically(long_name, "long").ok());
  EXPECT_EQ(read_bytes(long_name), "long");
  EXPECT_EQ(list_dir(dir.file("")).size(), 2u);
}

TEST(AtomicFile, BadPathsAreInputErrorsNamingThePath) {
  TempDir dir;
  write_bytes(dir.file("regular"), "x");
  fs::create_directory(dir.file("sub"));
  const std::string missing = dir.file("missing/out.txt");
  const std::string under_file = dir.file("regular/out.txt");
  const std::string is_dir = dir.file("sub");
  struct Case {
    std::string path, what;
  };
  for (const Case& c : {Case{missing, "output directory does not exist"}, Case{under_file, "output directory does not exist"},
                        Case{is_dir, "is a directory"}, Case{"", "empty output path"}}) {
    const Status s = write_file_atomically(c.path, "x");
    EXPECT_EQ(s.code(), ErrorCode::bad_input) << c.path;
    expect_one_line_naming(s, c.path, c.what);
    EXPECT_EQ(check_output_file(c.path).message(), s.message());
  }
  EXPECT_TRUE(check_output_file(dir.file("new.txt")).ok());
  EXPECT_EQ(list_dir(dir.file("")), (std::vector<std::string>{"regular", "sub"}));
  EXPECT_TRUE(fs::is_empty(dir.file("sub")));
}

TEST(AtomicFile, UnwritableDirectoryIsAnInputError) {
  if (::geteuid() == 0) GTEST_SKIP() << "root ignores directory permissions";
  TempDir dir;
  const std::string locked = dir.file("locked");
  fs::create_directory(locked);
  write_bytes(locked + "/out.txt", "before");
  fs::permissions(locked, fs::perms::owner_read | fs::perms::owner_exec);
  const Status s = write_file_atomically(locked + "/out.txt", "after");
  fs::permissions(locked, fs::perms::owner_all);
  EXPECT_EQ(s.code(), ErrorCode::bad_input);
  expect_one_line_naming(s, locked + "/out.txt", "not writable");
  EXPECT_EQ(list_dir(locked), std::vector<std::string>{"out.txt"});
  EXPECT_EQ(read_bytes(locked + "/out.txt"), "before");
}

// The temporary removed under the writer (a cleaner, a user): the rename fails, the target keeps
// its content and the error says what happened.
TEST(AtomicFile, FailedRenameKeepsTheTarget) {
  TempDir dir;
  const std::string path = dir.file("keep.txt");
  write_bytes(path, "before");
  auto file = AtomicFile::open(path);
  ASSERT_TRUE(file.ok());
  ASSERT_TRUE(file->write("after").ok());
  ASSERT_TRUE(fs::remove(file->temp_path()));
  const Status s = file->commit();
  EXPECT_EQ(s.code(), ErrorCode::internal);
  expect_one_line_naming(s, path, "No such file or directory");
  EXPECT_EQ(read_bytes(path), "before");
  EXPECT_EQ(list_dir(dir.file("")), std::vector<std::string>{"keep.txt"});
}

// A real write error: a child process with a file-size limit (EFBIG instead of SIGXFSZ), writing
// more than the limit allows. Small contents fail when flushed by commit(), large ones in write().
// The child sends the Status message back through a pipe.
std::string write_with_size_limit(const std::string& path, size_t bytes, rlim_t limit) {
  int fds[2];
  if (::pipe(fds) != 0) return "pipe failed";
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::close(fds[0]);
    ::signal(SIGXFSZ, SIG_IGN);
    const rlimit lim{limit, limit};
    ::setrlimit(RLIMIT_FSIZE, &lim);
    const Status s = write_file_atomically(path, content(4, bytes));
    const std::string msg = s.ok() ? "ok" : s.message();
    const ssize_t n = ::write(fds[1], msg.data(), msg.size());
    ::_exit(n == static_cast<ssize_t>(msg.size()) ? 0 : 1);
  }
  ::close(fds[1]);
  std::string msg;
  char buf[512];
  ssize_t n;
  while ((n = ::read(fds[0], buf, sizeof(buf))) > 0) msg.append(buf, static_cast<size_t>(n));
  ::close(fds[0]);
  int status = 0;
  ::waitpid(pid, &status, 0);
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) return "child failed";
  return msg;
}

TEST(AtomicFile, WriteErrorLeavesTheExistingOutputAndNoTemporary) {
  TempDir dir;
  const std::string path = dir.file("out.bin");
  write_bytes(path, "previous output");
  for (const size_t bytes : {size_t(3000), size_t(4) << 20}) {
    const std::string msg = write_with_size_limit(path, bytes, 1000);
    EXPECT_NE(msg.find(path + ": write failed: File too large"), std::string::npos) << bytes << ": " << msg;
    EXPECT_EQ(read_bytes(path), "previous output");
    EXPECT_EQ(list_dir(dir.file("")), std::vector<std::string>{"out.bin"});
  }
  EXPECT_EQ(write_with_size_limit(path, 500, 1000), "ok");
  EXPECT_EQ(read_bytes(path), content(4, 500));
}

// Several processes writing the same output over and over: every write succeeds, a reader only
// ever sees one writer's whole content, and no temporary is left.
TEST(AtomicFile, ConcurrentWritersOfOneOutput) {
  TempDir dir;
  const std::string path = dir.file("shared.bin");
  constexpr int kWriters = 3, kRounds = 40;
  const size_t size_of[kWriters] = {size_t(1) << 20, (size_t(1) << 20) + 4097, 300000};
  std::vector<std::string> contents;
  for (int w = 0; w < kWriters; ++w) contents.push_back(content(w, size_of[w]));

  std::vector<pid_t> pids;
  for (int w = 0; w < kWriters; ++w) {
    const pid_t pid = ::fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      int failures = 0;
      for (int r = 0; r < kRounds; ++r) failures += write_file_atomically(path, contents[w]).ok() ? 0 : 1;
      ::_exit(failures == 0 ? 0 : 1);
    }
    pids.push_back(pid);
  }
  // Read while they write; each writer's exit code says whether all of its writes succeeded.
  std::vector<int> exit_codes(kWriters, -1);
  int reads = 0, torn = 0;
  for (int done = 0; done < kWriters;) {
    for (int w = 0; w < kWriters; ++w) {
      int status = 0;
      if (exit_codes[w] == -1 && ::waitpid(pids[w], &status, WNOHANG) == pids[w]) {
        exit_codes[w] = WIFEXITED(status) ? WEXITSTATUS(status) : 128;
        ++done;
      }
    }
    if (!fs::exists(path)) continue;
    const std::string seen = read_bytes(path);
    ++reads;
    torn += std::find(contents.begin(), contents.end(), seen) == contents.end() ? 1 : 0;
  }
  EXPECT_EQ(exit_codes, std::vector<int>(kWriters, 0));
  EXPECT_EQ(torn, 0) << "of " << reads << " reads";
  const std::string final_content = read_bytes(path);
  EXPECT_NE(std::find(contents.begin(), contents.end(), final_content), contents.end());
  EXPECT_EQ(list_dir(dir.file("")), std::vector<std::string>{"shared.bin"});
}

}  // namespace
}  // namespace mm
