// Writing an output file atomically: the bytes go to a uniquely named temporary file beside the
// target, which is renamed onto the target only when everything was written. A reader, a failed
// run or a second process writing the same path never sees (or leaves) a partial file.
#pragma once

#include <cstdint>
#include <cstdio>
#include <string>
#include <string_view>

#include "meshmosaic/core/status.h"

namespace mm {

// Whether `path` can be an output file: its directory exists and is writable and the path is
// not a directory. bad_input otherwise. Cheap; callers run it before any long work.
Status check_output_file(const std::string& path);

// One output file being written. Not copyable; movable.
//
//   MM_ASSIGN_OR_RETURN(AtomicFile out, AtomicFile::open(path));
//   MM_RETURN_IF_ERROR(out.write(bytes));
//   MM_RETURN_IF_ERROR(out.commit());
//
// Destroying it without a successful commit() removes the temporary file; the target is then
// untouched (its previous content, if any, stays).
class AtomicFile {
 public:
  // Runs check_output_file(path), then creates the temporary ".<name>.<random>.tmp" in the
  // target's directory with mode 0666 & ~umask, as a plain new file would get.
  static Result<AtomicFile> open(const std::string& path);

  AtomicFile() = default;  // no file (is_open() is false), for outputs that are optional
  AtomicFile(AtomicFile&& other) noexcept;
  AtomicFile& operator=(AtomicFile&& other) noexcept;
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;
  ~AtomicFile();

  Status write(const void* data, size_t n);
  Status write(std::string_view bytes) { return write(bytes.data(), bytes.size()); }

  // The open stream, for writers that need more than write() (seeking back to patch a header).
  // Errors on it are sticky and make commit() fail.
  std::FILE* stream() { return file_; }

  // Flushes, closes and renames onto the target. After it (success or not) the file is closed;
  // on failure the temporary file is removed.
  Status commit();

  bool is_open() const { return file_ != nullptr; }
  const std::string& path() const { return path_; }
  const std::string& temp_path() const { return temp_path_; }

 private:
  AtomicFile(std::string path, std::string temp_path, std::FILE* file);
  void discard();
  Status fail(const std::string& what, int err);

  std::string path_;
  std::string temp_path_;
  std::FILE* file_ = nullptr;
};

// The whole of `bytes` as the new content of `path`, atomically.
Status write_file_atomically(const std::string& path, std::string_view bytes);

}  // namespace mm
