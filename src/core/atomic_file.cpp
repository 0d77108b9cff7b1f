#include "meshmosaic/core/atomic_file.h"

#include <fcntl.h>
#include <sys/random.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <system_error>
#include <utility>

namespace mm {

namespace fs = std::filesystem;

namespace {

// Random enough that concurrent writers (other processes, other hosts on a shared disk) pick
// different names; O_EXCL makes a clash an EEXIST and a retry, never a shared file.
std::string random_suffix() {
  static std::atomic<uint64_t> counter{0};
  uint64_t r = 0;
  if (::getrandom(&r, sizeof(r), GRND_NONBLOCK) != static_cast<ssize_t>(sizeof(r))) {
    r = static_cast<uint64_t>(std::chrono::steady_clock::now().time_since_epoch().count()) ^
        (static_cast<uint64_t>(::getpid()) << 40);
  }
  r ^= counter.fetch_add(1) * 0x9e3779b97f4a7c15ULL;
  static constexpr char kAlphabet[] = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789";
  std::string s(8, '0');
  for (char& c : s) {
    c = kAlphabet[r % 62];
    r /= 62;
  }
  return s;
}

// Errors that mean the path cannot name a new file there: the caller's input, not the system.
bool is_path_error(int err) {
  return err == ENOENT || err == ENOTDIR || err == EACCES || err == EPERM || err == EROFS || err == EISDIR ||
         err == ENAMETOOLONG || err == ELOOP;
}

}  // namespace

Status check_output_file(const std::string& path) {
  if (path.empty()) return input_error("empty output path");
  std::error_code ec;
  const fs::path target(path);
  const fs::path dir = target.has_parent_path() ? target.parent_path() : fs::path(".");
  if (!fs::is_directory(dir, ec)) return input_error(path + ": output directory does not exist");
  if (fs::is_directory(target, ec)) return input_error(path + ": is a directory");
  if (::access(dir.c_str(), W_OK) != 0) return input_error(path + ": output directory is not writable");
  return {};
}

Result<AtomicFile> AtomicFile::open(const std::string& path) {
  MM_RETURN_IF_ERROR(check_output_file(path));
  const fs::path target(path);
  // Hidden, and in the target's directory so that the final rename stays in one filesystem.
  // The name is cut so the temporary fits NAME_MAX even when the target's name nearly does.
  const std::string name = target.filename().string().substr(0, 200);
  int fd = -1;
  std::string temp;
  for (int attempt = 0; attempt < 100 && fd < 0; ++attempt) {
    temp = (target.parent_path() / ("." + name + "." + random_suffix() + ".tmp")).string();
    // Mode 0666 through open(): the kernel applies the umask (and a default ACL), so the output
    // gets the permissions of any new file, unlike mkstemp's fixed 0600.
    fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    if (fd < 0 && errno != EEXIST) break;
  }
  if (fd < 0) {
    const int err = errno;
    const std::string what = path + ": cannot create a temporary file beside it: " + std::strerror(err);
    return is_path_error(err) ? input_error(what) : internal_error(what);
  }
  std::FILE* file = ::fdopen(fd, "wb");
  if (file == nullptr) {
    const int err = errno;
    ::close(fd);
    ::unlink(temp.c_str());
    return internal_error(path + ": cannot open a stream: " + std::strerror(err));
  }
  return AtomicFile(path, std::move(temp), file);
}

AtomicFile::AtomicFile(std::string path, std::string temp_path, std::FILE* file)
    : path_(std::move(path)), temp_path_(std::move(temp_path)), file_(file) {}

AtomicFile::AtomicFile(AtomicFile&& other) noexcept
    : path_(std::move(other.path_)),
      temp_path_(std::exchange(other.temp_path_, {})),
      file_(std::exchange(other.file_, nullptr)) {}

AtomicFile& AtomicFile::operator=(AtomicFile&& other) noexcept {
  if (this != &other) {
    discard();
    path_ = std::move(other.path_);
    temp_path_ = std::exchange(other.temp_path_, {});
    file_ = std::exchange(other.file_, nullptr);
  }
  return *this;
}

AtomicFile::~AtomicFile() { discard(); }

void AtomicFile::discard() {
  if (file_ != nullptr) std::fclose(file_);
  file_ = nullptr;
  if (!temp_path_.empty()) ::unlink(temp_path_.c_str());
  temp_path_.clear();
}

Status AtomicFile::fail(const std::string& what, int err) {
  discard();
  return internal_error(path_ + ": " + what + (err != 0 ? std::string(": ") + std::strerror(err) : std::string()));
}

Status AtomicFile::write(const void* data, size_t n) {
  if (file_ == nullptr) return internal_error(path_ + ": not open for writing");
  if (n != 0 && std::fwrite(data, 1, n, file_) != n) return fail("write failed", errno);
  return {};
}

// No fsync: the guarantee is against failed, interrupted and concurrent runs, which rename alone
// gives; every output can be made again from its inputs, and syncing each dumped patch or a
// multi-GB model would cost seconds on a busy disk for the power-loss case only.
Status AtomicFile::commit() {
  if (file_ == nullptr) return internal_error(path_ + ": not open for writing");
  errno = 0;
  if (std::fflush(file_) != 0 || std::ferror(file_) != 0) return fail("write failed", errno);
  std::FILE* file = std::exchange(file_, nullptr);
  if (std::fclose(file) != 0) return fail("write failed", errno);
  if (std::rename(temp_path_.c_str(), path_.c_str()) != 0) return fail("cannot rename the temporary file onto it", errno);
  temp_path_.clear();
  return {};
}

Status write_file_atomically(const std::string& path, std::string_view bytes) {
  MM_ASSIGN_OR_RETURN(AtomicFile file, AtomicFile::open(path));
  MM_RETURN_IF_ERROR(file.write(bytes));
  return file.commit();
}

}  // namespace mm
