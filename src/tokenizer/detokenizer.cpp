#include "meshmosaic/tokenizer/detokenizer.h"

#include <algorithm>
#include <array>
#include <numeric>
#include <queue>

#include "meshmosaic/tokenizer/quantize.h"

namespace mm {
namespace {

bool is_fan_patch(Token t) { return t >= vocab::fan_patch_begin && t < vocab::fan_patch_end; }

bool inside_grid(const GridCoord& k) {
  for (int32_t c : k) {
    if (c < 0 || c >= vocab::quant_levels) return false;
  }
  return true;
}

}  // namespace

Framing frame_stream(std::span<const Token> stream) {
  Framing f;
  f.end = stream.size();
  if (!stream.empty() && stream[0] == vocab::bos) {
    f.had_bos = true;
    f.begin = 1;
  }
  for (size_t i = f.begin; i < stream.size(); ++i) {
    if (stream[i] >= vocab::eos) {
      f.end = i;
      f.terminated = true;
      break;
    }
  }
  return f;
}

Mesh Detokenized::soup() const {
  Mesh mesh;
  mesh.vertices.reserve(corners.size());
  for (const GridCoord& k : corners) mesh.vertices.push_back(undiscretize(k));
  mesh.faces.resize(n_faces());
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    const auto i = static_cast<int32_t>(3 * f);
    mesh.faces[f] = {i, i + 1, i + 2};
  }
  return mesh;
}

Detokenized detokenize(std::span<const Token> tokens, const DetokenizeOptions& options) {
  Detokenized out;
  const size_t n = tokens.size();
  out.stats.tokens = n;
  if (n == 1) out.stats.ignored_tokens = 1;  // DeepMesh never forms a segment from one token
  std::vector<GridCoord> verts;              // (n_segment_vertices, 3)

  // One segment tokens[b, e): state patch = 0, block = 0 (not the valid 64); a leading P* is a
  // patch (DeepMesh subtracts 4672 in place; we read it shifted instead).
  auto decode_segment = [&](size_t b, size_t e, bool complete) {
    verts.clear();
    int32_t patch = 0, block = 0;
    for (size_t j = b; j < e; ++j) {
      Token t = tokens[j];
      if (j == b && is_fan_patch(t)) t -= vocab::fan_patch_begin;
      switch (vocab::token_type(t)) {
        case vocab::TokenType::offset: {
          const GridCoord k = vocab::grid_from_tokens(patch, block, t);
          if (!inside_grid(k)) ++out.stats.outside_vertices;
          verts.push_back(k);
          break;
        }
        case vocab::TokenType::block: block = t; break;
        case vocab::TokenType::patch: patch = t; break;
        default: ++out.stats.ignored_tokens; break;
      }
    }
    const auto fan = static_cast<int32_t>(out.stats.segments++);
    out.stats.vertices += verts.size();
    if (verts.size() < 3) {
      ++out.stats.dropped_segments;
      out.stats.dropped_vertices += verts.size();
      return;
    }
    for (size_t j = 1; j + 1 < verts.size(); ++j) {
      out.corners.push_back(verts[0]);
      out.corners.push_back(verts[j]);
      out.corners.push_back(verts[j + 1]);
      out.face_fan.push_back(fan);
      out.face_complete.push_back(complete ? 1 : 0);
    }
  };

  size_t start = 0;
  for (size_t i = 0; i < n; ++i) {
    const bool last = i + 1 == n;
    if (!(is_fan_patch(tokens[i]) || last) || i == 0) continue;
    if (!last) {
      decode_segment(start, i, true);
    } else {
      // The tail segment; a P* as the very last token starts a fan with nothing in it, which
      // still closes the one before.
      decode_segment(start, n, is_fan_patch(tokens[i]) || options.stream_terminated);
    }
    start = i;
  }
  out.stats.faces = out.face_fan.size();
  return out;
}

Detokenized decode_stream(std::span<const Token> stream) {
  const Framing f = frame_stream(stream);
  DetokenizeOptions options;
  options.stream_terminated = f.terminated;
  return detokenize(stream.subspan(f.begin, f.end - f.begin), options);
}

size_t fix_orientation(Mesh& mesh, size_t* n_components, size_t* n_closed) {
  const size_t n_faces = mesh.faces.size();
  auto degenerate = [&](size_t f) {
    const Face& t = mesh.faces[f];
    return t[0] == t[1] || t[1] == t[2] || t[0] == t[2];
  };
  // Directed edges of non-degenerate faces, grouped by undirected edge.
  struct HalfEdge {
    int32_t lo, hi;  // undirected key
    int32_t face;
    bool forward;    // stored as lo -> hi in the face
  };
  std::vector<HalfEdge> edges;  // (3 * n_faces)
  edges.reserve(3 * n_faces);
  for (size_t f = 0; f < n_faces; ++f) {
    if (degenerate(f)) continue;
    const Face& t = mesh.faces[f];
    for (int i = 0; i < 3; ++i) {
      const int32_t a = t[i], b = t[(i + 1) % 3];
      edges.push_back({std::min(a, b), std::max(a, b), static_cast<int32_t>(f), a < b});
    }
  }
  std::sort(edges.begin(), edges.end(), [](const HalfEdge& x, const HalfEdge& y) {
    if (x.lo != y.lo) return x.lo < y.lo;
    if (x.hi != y.hi) return x.hi < y.hi;
    return x.face < y.face;
  });
  // Adjacency through 2-face edges: (neighbour, same_direction); `open_face` marks faces with an
  // edge not shared by exactly two faces.
  std::vector<std::vector<std::pair<int32_t, bool>>> adj(n_faces);
  std::vector<uint8_t> open_face(n_faces, 0);  // (n_faces)
  for (size_t i = 0; i < edges.size();) {
    size_t j = i;
    while (j < edges.size() && edges[j].lo == edges[i].lo && edges[j].hi == edges[i].hi) ++j;
    if (j - i == 2 && edges[i].face != edges[i + 1].face) {
      const bool same = edges[i].forward == edges[i + 1].forward;
      adj[edges[i].face].emplace_back(edges[i + 1].face, same);
      adj[edges[i + 1].face].emplace_back(edges[i].face, same);
    } else {
      for (size_t m = i; m < j; ++m) open_face[edges[m].face] = 1;
    }
    i = j;
  }

  std::vector<int8_t> flip(n_faces, -1);  // (n_faces): -1 unassigned, else flip parity
  std::vector<int32_t> members;
  std::queue<int32_t> queue;
  size_t flipped = 0, components = 0, closed = 0;
  for (size_t root = 0; root < n_faces; ++root) {
    if (flip[root] >= 0 || degenerate(root)) continue;
    ++components;
    members.clear();
    flip[root] = 0;
    queue.push(static_cast<int32_t>(root));
    bool is_closed = true;
    while (!queue.empty()) {
      const int32_t f = queue.front();
      queue.pop();
      members.push_back(f);
      if (open_face[f]) is_closed = false;
      for (const auto& [g, same] : adj[f]) {
        if (flip[g] >= 0) continue;
        // Equal directions on the shared edge mean opposite windings.
        flip[g] = static_cast<int8_t>(flip[f] ^ (same ? 1 : 0));
        queue.push(g);
      }
    }
    size_t n_flip = 0;
    for (int32_t f : members) n_flip += static_cast<size_t>(flip[f]);
    if (2 * n_flip > members.size()) {
      for (int32_t f : members) flip[f] ^= 1;
    }
    if (is_closed) {
      ++closed;
      // Signed volume of the consistently wound surface.
      double volume = 0.0;
      for (int32_t f : members) {
        Face t = mesh.faces[f];
        if (flip[f]) std::swap(t[1], t[2]);
        volume += mesh.vertices[t[0]].dot(mesh.vertices[t[1]].cross(mesh.vertices[t[2]]));
      }
      if (volume < 0.0) {
        for (int32_t f : members) flip[f] ^= 1;
      }
    }
    for (int32_t f : members) {
      if (flip[f]) {
        std::swap(mesh.faces[f][1], mesh.faces[f][2]);
        ++flipped;
      }
    }
  }
  if (n_components) *n_components = components;
  if (n_closed) *n_closed = closed;
  return flipped;
}

PostprocessedMesh postprocess_decoded(const Mesh& input, const PostprocessOptions& options) {
  PostprocessedMesh out;
  Mesh& mesh = out.mesh;
  mesh.vertices = input.vertices;
  if (options.swap_xz) {
    for (Vec3& p : mesh.vertices) p = Vec3(p.z(), p.y(), p.x());
  }
  std::vector<Face> faces = input.faces;  // (n_faces, 3)

  if (options.merge_vertices && !mesh.vertices.empty()) {
    const size_t nv = mesh.vertices.size();
    std::vector<int32_t> order(nv);  // (nv)
    std::iota(order.begin(), order.end(), 0);
    auto less = [&](int32_t a, int32_t b) {
      const Vec3& p = mesh.vertices[a];
      const Vec3& q = mesh.vertices[b];
      if (p.x() != q.x()) return p.x() < q.x();
      if (p.y() != q.y()) return p.y() < q.y();
      if (p.z() != q.z()) return p.z() < q.z();
      return a < b;
    };
    std::sort(order.begin(), order.end(), less);
    std::vector<int32_t> rep(nv);  // (nv): first occurrence of the vertex's position
    for (size_t i = 0; i < nv;) {
      size_t j = i;
      while (j < nv && mesh.vertices[order[j]] == mesh.vertices[order[i]]) ++j;
      for (size_t m = i; m < j; ++m) rep[order[m]] = order[i];
      i = j;
    }
    std::vector<int32_t> new_index(nv, -1);  // (nv)
    std::vector<Vec3> merged;
    for (size_t v = 0; v < nv; ++v) {
      if (rep[v] == static_cast<int32_t>(v)) {
        new_index[v] = static_cast<int32_t>(merged.size());
        merged.push_back(mesh.vertices[v]);
      }
    }
    for (size_t v = 0; v < nv; ++v) new_index[v] = new_index[rep[v]];
    out.report.merged_vertices = nv - merged.size();
    mesh.vertices = std::move(merged);
    for (Face& t : faces) {
      for (int32_t& c : t) c = new_index[c];
    }
  }

  std::vector<int32_t> keep;  // input faces kept, in order
  keep.reserve(faces.size());
  if (options.unique_faces) {
    std::vector<std::pair<std::array<int32_t, 3>, int32_t>> keyed(faces.size());
    for (size_t f = 0; f < faces.size(); ++f) {
      std::array<int32_t, 3> k = faces[f];
      std::sort(k.begin(), k.end());
      keyed[f] = {k, static_cast<int32_t>(f)};
    }
    std::sort(keyed.begin(), keyed.end());
    std::vector<uint8_t> first(faces.size(), 0);  // (n_faces)
    for (size_t i = 0; i < keyed.size(); ++i) {
      if (i == 0 || keyed[i].first != keyed[i - 1].first) first[keyed[i].second] = 1;
    }
    for (size_t f = 0; f < faces.size(); ++f) {
      if (first[f]) keep.push_back(static_cast<int32_t>(f));
    }
    out.report.duplicate_faces = faces.size() - keep.size();
  } else {
    keep.resize(faces.size());
    std::iota(keep.begin(), keep.end(), 0);
  }
  mesh.faces.reserve(keep.size());
  for (int32_t f : keep) {
    mesh.faces.push_back(faces[f]);
    out.face_source.push_back(f);
    const Face& t = faces[f];
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) ++out.report.degenerate_faces;
  }
  if (options.fix_orientation) {
    out.report.flipped_faces =
        fix_orientation(mesh, &out.report.components, &out.report.closed_components);
  }
  return out;
}

}  // namespace mm
