// `--segment labels:FILE`: the user's patches. The file has one label per face of the input as
// read (degenerate faces included), so it is written against the file the user has, not against
// the cleaned mesh; here it is read, carried through the cleaning map and split into
// edge-connected pieces. The one place labels files are read.
#include <cstdint>
#include <filesystem>
#include <fstream>

#include "shared.h"

namespace mm::segment_modes {

namespace {

// One non-negative integer per line, blank lines ignored; exactly n_faces of them.
Result<std::vector<int32_t>> read_label_file(const std::string& path, size_t n_faces) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return input_error(path + ": no such labels file");
  std::ifstream in(path);
  if (!in) return input_error(path + ": cannot open labels file");
  std::vector<int32_t> labels;
  std::string line;
  size_t line_number = 0;
  while (std::getline(in, line)) {
    ++line_number;
    const size_t first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos) continue;
    const size_t last = line.find_last_not_of(" \t\r");
    const std::string word = line.substr(first, last - first + 1);
    size_t used = 0;
    long value = -1;
    try {
      value = std::stol(word, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != word.size() || value < 0 || value > INT32_MAX)
      return input_error(path + ": line " + std::to_string(line_number) + ": '" + printable(word) +
                         "' is not a non-negative integer label");
    if (labels.size() >= n_faces)
      return input_error(path + ": more labels than the mesh's " + std::to_string(n_faces) + " faces");
    labels.push_back(static_cast<int32_t>(value));
  }
  if (labels.size() != n_faces)
    return input_error(path + ": " + std::to_string(labels.size()) + " labels for a mesh of " +
                       std::to_string(n_faces) + " faces");
  return labels;
}

}  // namespace

Result<std::vector<int32_t>> file_labels(const FaceGraph& g, const std::string& path,
                                         const std::vector<int32_t>& input_face, size_t n_input_faces) {
  MM_ASSIGN_OR_RETURN(const std::vector<int32_t> per_input_face, read_label_file(path, n_input_faces));
  std::vector<int32_t> labels(g.n_faces());
  for (size_t f = 0; f < labels.size(); ++f) labels[f] = per_input_face[input_face[f]];
  return label_pieces(g, labels);
}

}  // namespace mm::segment_modes
