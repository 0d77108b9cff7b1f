#include "fallback.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <optional>

#include "meshmosaic/eval/point_metrics.h"
#include "meshmosaic/mesh/decimate.h"
#include "meshmosaic/mesh/seams.h"
#include "meshmosaic/pipeline/assemble.h"
#include "patch_frame.h"

namespace mm::fallback {

namespace {

// Rounds of "fall back next to an open seam, assemble again" before every patch falls back.
constexpr int kMaxRounds = 6;
// Decimation target when no piece fits (output faces per input face).
constexpr double kDefaultFaceRatio = 0.25;

// Output faces per input face of a typical patch: the median over the pieces that fit, else over
// every piece with faces.
double typical_face_ratio(const std::vector<PatchInfo>& patches, const std::vector<GeneratedPiece>& pieces) {
  for (const bool fitting_only : {true, false}) {
    std::vector<double> ratios;
    for (const GeneratedPiece& p : pieces)
      if (!p.mesh.faces.empty() && (!fitting_only || !p.poor))
        ratios.push_back(double(p.mesh.faces.size()) / double(patches[p.id].faces.size()));
    if (ratios.empty()) continue;
    std::nth_element(ratios.begin(), ratios.begin() + ratios.size() / 2, ratios.end());
    return ratios[ratios.size() / 2];
  }
  return kDefaultFaceRatio;
}

// The loops of the mesh with vertices below `split` (generated faces) matched one to one with
// the loops of the rest (fallback faces): a pair when each is the other's choice, a loop choosing
// the loop of the other side that holds the nearest border vertex to most of its vertices.
// Returns the pairs zipped; strip faces take the patch of a fallback face at the loop.
size_t zip_seams(Mesh& mesh, std::vector<int32_t>& face_patch, int32_t split) {
  const std::vector<std::vector<int32_t>> loops = boundary_loops(mesh);
  std::vector<int32_t> side[2];  // loop indices: generated, fallback
  for (size_t l = 0; l < loops.size(); ++l) side[loops[l][0] >= split ? 1 : 0].push_back(int32_t(l));
  if (side[0].empty() || side[1].empty()) return 0;

  // choice[s][i]: the loop (index into side[1 - s]) that side s's i-th loop chooses.
  std::vector<int32_t> choice[2];
  for (int s = 0; s < 2; ++s) {
    const std::vector<int32_t>& other = side[1 - s];
    std::vector<Vec3> points;      // (n_points, 3) every vertex of the other side's loops
    std::vector<int32_t> owner;    // (n_points) its loop, index into other
    for (size_t o = 0; o < other.size(); ++o)
      for (int32_t v : loops[other[o]]) points.push_back(mesh.vertices[v]), owner.push_back(int32_t(o));
    const PointTree tree(std::move(points));
    for (int32_t l : side[s]) {
      std::vector<int32_t> votes(other.size(), 0);
      for (int32_t v : loops[l]) ++votes[owner[tree.nearest(mesh.vertices[v]).index]];
      choice[s].push_back(int32_t(std::max_element(votes.begin(), votes.end()) - votes.begin()));
    }
  }
  std::vector<int32_t> patch_of_vertex(mesh.vertices.size(), -1);
  for (size_t f = 0; f < mesh.faces.size(); ++f)
    for (int32_t v : mesh.faces[f]) patch_of_vertex[v] = face_patch[f];
  const auto simple = [](std::vector<int32_t> loop) {
    std::sort(loop.begin(), loop.end());
    return std::adjacent_find(loop.begin(), loop.end()) == loop.end();
  };
  size_t zipped = 0;
  for (size_t i = 0; i < side[0].size(); ++i) {
    const int32_t j = choice[0][i];
    if (choice[1][size_t(j)] != int32_t(i)) continue;
    const std::vector<int32_t>& a = loops[side[0][i]];
    const std::vector<int32_t>& b = loops[side[1][size_t(j)]];
    if (!simple(a) || !simple(b)) continue;
    const size_t before = mesh.faces.size();
    zip_loops(mesh, a, b);
    face_patch.resize(mesh.faces.size(), patch_of_vertex[b[0]]);
    zipped += mesh.faces.size() > before;
  }
  return zipped;
}

// Patches of the faces on an edge with one face or more than two.
std::vector<int32_t> patches_at_bad_edges(const Mesh& mesh, const std::vector<int32_t>& face_patch) {
  std::vector<std::pair<std::pair<int32_t, int32_t>, int32_t>> edges;  // (edge, face)
  edges.reserve(3 * mesh.faces.size());
  for (size_t f = 0; f < mesh.faces.size(); ++f)
    for (int c = 0; c < 3; ++c) {
      const int32_t u = mesh.faces[f][c], v = mesh.faces[f][(c + 1) % 3];
      edges.push_back({{std::min(u, v), std::max(u, v)}, int32_t(f)});
    }
  std::sort(edges.begin(), edges.end());
  std::vector<int32_t> out;
  for (size_t i = 0; i < edges.size();) {
    size_t j = i + 1;
    while (j < edges.size() && edges[j].first == edges[i].first) ++j;
    if (j - i != 2)
      for (size_t k = i; k < j; ++k) out.push_back(face_patch[size_t(edges[k].second)]);
    i = j;
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

}  // namespace

FallbackAssembly assemble_with_fallback(const Mesh& shape, const std::vector<PatchInfo>& patches,
                                        const std::vector<GeneratedPiece>& pieces, double index_cell,
                                        bool input_closed) {
  const size_t n = pieces.size();
  std::vector<uint8_t> fell_back(n);
  for (size_t k = 0; k < n; ++k) fell_back[k] = pieces[k].poor || pieces[k].mesh.faces.empty();
  std::vector<int32_t> piece_of_patch(patches.size(), -1);
  for (size_t k = 0; k < n; ++k) piece_of_patch[size_t(pieces[k].id)] = int32_t(k);

  const double ratio = typical_face_ratio(patches, pieces);
  std::vector<std::optional<Mesh>> decimated(n);
  const auto fallback_mesh = [&](size_t k) -> const Mesh& {
    if (!decimated[k]) {
      const std::vector<int32_t>& faces = patches[size_t(pieces[k].id)].faces;
      const size_t target = std::max<size_t>(1, size_t(std::llround(ratio * double(faces.size()))));
      decimated[k] = decimate_with_border_locked(patch_frame::extract_faces(shape, faces), target).mesh;
    }
    return *decimated[k];
  };

  for (int round = 0;; ++round) {
    Assembler generated(index_cell), replaced(index_cell);
    for (size_t k = 0; k < n; ++k) {
      const GeneratedPiece& p = pieces[k];
      const PatchInfo& patch = patches[size_t(p.id)];
      if (fell_back[k])
        patch_frame::assemble_patch(replaced, fallback_mesh(k), patch, p.id, p.to_local, Vec3::Zero());
      else
        patch_frame::assemble_patch(generated, p.mesh, patch, p.id, p.to_local, p.displacement);
    }
    FallbackAssembly out;
    out.mesh = generated.mesh();
    out.face_patch = generated.face_patch();
    const int32_t split = int32_t(out.mesh.vertices.size());
    const Mesh second = replaced.mesh();
    for (const Vec3& v : second.vertices) out.mesh.vertices.push_back(v);
    for (const Face& f : second.faces) out.mesh.faces.push_back({f[0] + split, f[1] + split, f[2] + split});
    out.face_patch.insert(out.face_patch.end(), replaced.face_patch().begin(), replaced.face_patch().end());
    out.fell_back = fell_back;
    if (!input_closed) return out;
    out.zipped_seams = zip_seams(out.mesh, out.face_patch, split);

    bool marked = false;
    for (int32_t patch : patches_at_bad_edges(out.mesh, out.face_patch)) {
      const int32_t k = patch >= 0 ? piece_of_patch[size_t(patch)] : -1;
      if (k >= 0 && !fell_back[size_t(k)]) fell_back[size_t(k)] = 1, marked = true;
    }
    if (!marked) return out;
    if (round + 1 >= kMaxRounds) fell_back.assign(n, 1);
  }
}

}  // namespace mm::fallback
