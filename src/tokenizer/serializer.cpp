#include "meshmosaic/tokenizer/serializer.h"

#include <algorithm>
#include <functional>
#include <numeric>
#include <string>

#include "meshmosaic/tokenizer/quantize.h"

namespace mm {
namespace {

// Incidence structures for the fan walk, built once so that every fan costs time proportional to
// the faces it takes (plus logarithmic heap work), never to all faces still around its centre.
//
// For each vertex c, its "records" are the valid faces containing c as (u, v, face) with u < v
// the two other corners, sorted like DeepMesh sorts them. For each (c, w) with w a neighbour of
// c, a "slot" lists the records around c that contain w, in record order, with a head pointer
// past the visited ones and the count of unvisited such records (DeepMesh's `cnt[w]`).
class FanWalker {
 public:
  FanWalker(const std::vector<Face>& faces, const std::vector<uint8_t>& valid, size_t n_vertices)
      : faces_(faces), visited_(faces.size(), 1) {
    const size_t n_faces = faces.size();
    rec_begin_.assign(n_vertices + 1, 0);
    for (size_t f = 0; f < n_faces; ++f) {
      if (!valid[f]) continue;
      visited_[f] = 0;
      for (int32_t x : faces[f]) ++rec_begin_[x + 1];
    }
    for (size_t x = 0; x < n_vertices; ++x) rec_begin_[x + 1] += rec_begin_[x];
    const size_t n_rec = rec_begin_[n_vertices];
    rec_u_.resize(n_rec);
    rec_v_.resize(n_rec);
    rec_f_.resize(n_rec);
    {
      std::vector<int32_t> fill(rec_begin_.begin(), rec_begin_.end() - 1);  // (n_vertices)
      for (size_t f = 0; f < n_faces; ++f) {
        if (!valid[f]) continue;
        const Face& t = faces[f];
        for (int i = 0; i < 3; ++i) {
          const int32_t a = t[(i + 1) % 3], b = t[(i + 2) % 3];
          const int32_t pos = fill[t[i]]++;
          rec_u_[pos] = std::min(a, b);
          rec_v_[pos] = std::max(a, b);
          rec_f_[pos] = static_cast<int32_t>(f);
        }
      }
    }
    // Sort each vertex's records by (u, v, face).
    {
      std::vector<int32_t> idx;
      std::vector<int32_t> tu, tv, tf;
      for (size_t x = 0; x < n_vertices; ++x) {
        const int32_t b = rec_begin_[x], e = rec_begin_[x + 1];
        idx.resize(e - b);
        std::iota(idx.begin(), idx.end(), b);
        std::sort(idx.begin(), idx.end(), [&](int32_t i, int32_t j) {
          if (rec_u_[i] != rec_u_[j]) return rec_u_[i] < rec_u_[j];
          if (rec_v_[i] != rec_v_[j]) return rec_v_[i] < rec_v_[j];
          return rec_f_[i] < rec_f_[j];
        });
        tu.resize(idx.size());
        tv.resize(idx.size());
        tf.resize(idx.size());
        for (size_t i = 0; i < idx.size(); ++i) {
          tu[i] = rec_u_[idx[i]];
          tv[i] = rec_v_[idx[i]];
          tf[i] = rec_f_[idx[i]];
        }
        std::copy(tu.begin(), tu.end(), rec_u_.begin() + b);
        std::copy(tv.begin(), tv.end(), rec_v_.begin() + b);
        std::copy(tf.begin(), tf.end(), rec_f_.begin() + b);
      }
    }
    // Where each face sits in its corners' record lists.
    face_rec_.assign(n_faces, {-1, -1, -1});
    for (size_t x = 0; x < n_vertices; ++x) {
      for (int32_t pos = rec_begin_[x]; pos < rec_begin_[x + 1]; ++pos) {
        const Face& t = faces[rec_f_[pos]];
        const int corner = t[0] == static_cast<int32_t>(x) ? 0 : (t[1] == static_cast<int32_t>(x) ? 1 : 2);
        face_rec_[rec_f_[pos]][corner] = pos;
      }
    }
    // Slots: per centre, the distinct neighbours w in ascending order, each with the record
    // positions containing w in ascending order.
    slot_begin_.assign(n_vertices + 1, 0);
    rec_slot_u_.assign(n_rec, -1);
    rec_slot_v_.assign(n_rec, -1);
    link_.resize(2 * n_rec);
    std::vector<std::pair<int32_t, int32_t>> pairs;  // (w, record position)
    int32_t n_slots = 0;
    int32_t n_link = 0;
    for (size_t x = 0; x < n_vertices; ++x) {
      const int32_t b = rec_begin_[x], e = rec_begin_[x + 1];
      pairs.clear();
      for (int32_t pos = b; pos < e; ++pos) {
        pairs.emplace_back(rec_u_[pos], pos);
        pairs.emplace_back(rec_v_[pos], pos);
      }
      std::sort(pairs.begin(), pairs.end());
      slot_begin_[x] = n_slots;
      for (size_t i = 0; i < pairs.size(); ++i) {
        if (i == 0 || pairs[i].first != pairs[i - 1].first) {
          slot_w_.push_back(pairs[i].first);
          slot_link_begin_.push_back(n_link);
          ++n_slots;
        }
        const int32_t s = n_slots - 1;
        const int32_t pos = pairs[i].second;
        if (rec_u_[pos] == pairs[i].first) {
          rec_slot_u_[pos] = s;
        } else {
          rec_slot_v_[pos] = s;
        }
        link_[n_link++] = pos;
      }
    }
    slot_begin_[n_vertices] = n_slots;
    slot_link_begin_.push_back(n_link);
    slot_head_.assign(slot_link_begin_.begin(), slot_link_begin_.end() - 1);
    slot_count_.resize(n_slots);
    for (int32_t s = 0; s < n_slots; ++s) slot_count_[s] = slot_link_begin_[s + 1] - slot_link_begin_[s];
    // Min-heaps (by slot index = by w within a centre) of the slots whose count is 1; a slot
    // enters at most once because counts only decrease. Stale entries (count 0) pop lazily.
    heap_.resize(n_slots);
    heap_size_.assign(n_vertices, 0);
    for (size_t x = 0; x < n_vertices; ++x) {
      for (int32_t s = slot_begin_[x]; s < slot_begin_[x + 1]; ++s) {
        if (slot_count_[s] == 1) heap_push(static_cast<int32_t>(x), s);
      }
    }
    rec_head_.assign(rec_begin_.begin(), rec_begin_.end() - 1);
    remaining_.resize(n_vertices);
    for (size_t x = 0; x < n_vertices; ++x) remaining_[x] = rec_begin_[x + 1] - rec_begin_[x];
  }

  bool visited(int32_t f) const { return visited_[f] != 0; }
  int32_t remaining(int32_t c) const { return remaining_[c]; }

  // DeepMesh's start vertex around c: the smallest neighbour in exactly one unvisited record,
  // else the u of the first unvisited record. Returns the slot of that vertex (-1: no records).
  int32_t start_slot(int32_t c) {
    while (heap_size_[c] > 0) {
      const int32_t s = heap_[slot_begin_[c]];
      if (slot_count_[s] == 1) return s;
      heap_pop(c);
    }
    int32_t& head = rec_head_[c];
    while (head < rec_begin_[c + 1] && visited_[rec_f_[head]]) ++head;
    if (head == rec_begin_[c + 1]) return -1;
    return rec_slot_u_[head];
  }

  int32_t slot_vertex(int32_t s) const { return slot_w_[s]; }

  // The first unvisited record around the slot's centre containing the slot's vertex w: marks its
  // face visited and returns the slot of its other vertex (-1: none left). `face` gets the face.
  int32_t step(int32_t s, int32_t* face) {
    int32_t& head = slot_head_[s];
    const int32_t end = slot_link_begin_[s + 1];
    while (head < end && visited_[rec_f_[link_[head]]]) ++head;
    if (head == end) return -1;
    const int32_t pos = link_[head];
    *face = rec_f_[pos];
    visit(rec_f_[pos]);
    return rec_slot_u_[pos] == s ? rec_slot_v_[pos] : rec_slot_u_[pos];
  }

 private:
  void visit(int32_t f) {
    visited_[f] = 1;
    const Face& t = faces_[f];
    for (int i = 0; i < 3; ++i) {
      const int32_t pos = face_rec_[f][i];
      --remaining_[t[i]];
      for (int32_t s : {rec_slot_u_[pos], rec_slot_v_[pos]}) {
        if (--slot_count_[s] == 1) heap_push(t[i], s);
      }
    }
  }

  void heap_push(int32_t c, int32_t s) {
    int32_t* base = heap_.data() + slot_begin_[c];
    base[heap_size_[c]++] = s;
    std::push_heap(base, base + heap_size_[c], std::greater<int32_t>());
  }
  void heap_pop(int32_t c) {
    int32_t* base = heap_.data() + slot_begin_[c];
    std::pop_heap(base, base + heap_size_[c], std::greater<int32_t>());
    --heap_size_[c];
  }

  const std::vector<Face>& faces_;
  std::vector<uint8_t> visited_;            // (n_faces), invalid faces count as visited
  std::vector<int32_t> rec_begin_;          // (n_vertices + 1)
  std::vector<int32_t> rec_u_, rec_v_, rec_f_;  // (n_records)
  std::vector<int32_t> rec_slot_u_, rec_slot_v_;  // (n_records)
  std::vector<std::array<int32_t, 3>> face_rec_;  // (n_faces, 3): record position per corner
  std::vector<int32_t> rec_head_;           // (n_vertices): first possibly unvisited record
  std::vector<int32_t> remaining_;          // (n_vertices): unvisited faces around the vertex
  std::vector<int32_t> slot_begin_;         // (n_vertices + 1)
  std::vector<int32_t> slot_w_;             // (n_slots)
  std::vector<int32_t> slot_link_begin_;    // (n_slots + 1)
  std::vector<int32_t> slot_head_;          // (n_slots)
  std::vector<int32_t> slot_count_;         // (n_slots)
  std::vector<int32_t> link_;               // (2 * n_records): record positions per slot
  std::vector<int32_t> heap_;               // (n_slots): per-centre heaps, at slot_begin_[c]
  std::vector<int32_t> heap_size_;          // (n_vertices)
};

bool is_rotation_of(const Face& f, int32_t a, int32_t b, int32_t c) {
  return (f[0] == a && f[1] == b && f[2] == c) || (f[1] == a && f[2] == b && f[0] == c) ||
         (f[2] == a && f[0] == b && f[1] == c);
}

}  // namespace

Result<FanTraversal> build_fans(const GridMesh& mesh) {
  const auto n_vertices = static_cast<int64_t>(mesh.vertices.size());
  const std::vector<Face>& faces = mesh.faces;
  const size_t n_faces = faces.size();
  FanTraversal out;
  std::vector<uint8_t> valid(n_faces, 0);  // (n_faces)
  for (size_t f = 0; f < n_faces; ++f) {
    const Face& t = faces[f];
    for (int32_t v : t) {
      if (v < 0 || v >= n_vertices) {
        return input_error("face " + std::to_string(f) + " references vertex " + std::to_string(v) +
                           " of " + std::to_string(n_vertices));
      }
    }
    valid[f] = (t[0] != t[1] && t[1] != t[2] && t[0] != t[2]) ? 1 : 0;
    if (!valid[f]) ++out.dropped_faces;
  }

  // Orientation table: the last face with a given corner set decides whether (c, p0, p1) is
  // "forward". last_same[f] = highest valid face index with f's corner set.
  std::vector<int32_t> last_same(n_faces, -1);  // (n_faces)
  {
    std::vector<std::pair<std::array<int32_t, 3>, int32_t>> keyed;  // (n_valid)
    keyed.reserve(n_faces);
    for (size_t f = 0; f < n_faces; ++f) {
      if (!valid[f]) continue;
      std::array<int32_t, 3> k = faces[f];
      std::sort(k.begin(), k.end());
      keyed.emplace_back(k, static_cast<int32_t>(f));
    }
    std::sort(keyed.begin(), keyed.end());
    for (size_t i = 0; i < keyed.size();) {
      size_t j = i;
      while (j < keyed.size() && keyed[j].first == keyed[i].first) ++j;
      for (size_t m = i; m < j; ++m) last_same[keyed[m].second] = keyed[j - 1].second;
      i = j;
    }
  }

  FanWalker walker(faces, valid, static_cast<size_t>(n_vertices));
  std::vector<int32_t> degree(static_cast<size_t>(n_vertices), 0);  // (n_vertices): faces per vertex
  for (size_t f = 0; f < n_faces; ++f) {
    if (valid[f]) {
      for (int32_t v : faces[f]) ++degree[v];
    }
  }

  size_t cursor = 0;
  std::vector<int32_t> used_faces;
  while (true) {
    while (cursor < n_faces && walker.visited(static_cast<int32_t>(cursor))) ++cursor;
    if (cursor == n_faces) break;
    const Face& f0 = faces[cursor];
    // Centre: largest current degree on f0, first maximum in stored order.
    int32_t centre = f0[0];
    for (int i = 1; i < 3; ++i) {
      if (degree[f0[i]] > degree[centre]) centre = f0[i];
    }
    const int32_t n_records = walker.remaining(centre);
    Fan fan;
    fan.centre = centre;
    int32_t s = walker.start_slot(centre);
    if (s < 0) return internal_error("fan traversal found no face around a centre");
    fan.path.push_back(walker.slot_vertex(s));
    int32_t first_face = -1;
    while (true) {
      int32_t face = -1;
      s = walker.step(s, &face);
      if (s < 0) break;
      if (first_face < 0) first_face = face;
      fan.path.push_back(walker.slot_vertex(s));
    }
    if (fan.path.size() >= 2 &&
        !is_rotation_of(faces[last_same[first_face]], centre, fan.path[0], fan.path[1])) {
      std::reverse(fan.path.begin(), fan.path.end());
    }
    // DeepMesh's bookkeeping: the centre keeps the faces the walk did not take; path ends lose
    // one face, inner path positions two.
    degree[centre] = n_records - static_cast<int32_t>(fan.path.size()) + 1;
    for (size_t i = 0; i < fan.path.size(); ++i) {
      degree[fan.path[i]] -= (i == 0 || i + 1 == fan.path.size()) ? 1 : 2;
    }
    out.fans.push_back(std::move(fan));
  }
  for (int32_t d : degree) {
    if (d != 0) return internal_error("fan traversal left a vertex with non-zero degree");
  }
  return out;
}

std::vector<Token> emit_tokens(const GridMesh& mesh, const std::vector<Fan>& fans) {
  std::vector<Token> codes;
  if (fans.empty()) return codes;
  constexpr int32_t marker = -2;
  size_t n_rows = 0;
  for (const Fan& fan : fans) n_rows += fan.path.size() + 1;
  codes.reserve(3 * n_rows);

  const vocab::VertexTokens first = vocab::vertex_tokens(mesh.vertices[fans[0].centre]);
  int32_t cur_p = first.patch;
  int32_t cur_b = first.block;
  codes.push_back(cur_p);
  codes.push_back(cur_b);
  auto emit_row = [&](int32_t vertex) {
    const vocab::VertexTokens t = vocab::vertex_tokens(mesh.vertices[vertex]);
    if (t.patch == cur_p && t.block == cur_b) {
      codes.push_back(t.offset);
    } else if (t.patch == cur_p) {
      codes.push_back(t.block);
      codes.push_back(t.offset);
      cur_b = t.block;
    } else {
      // After a marker the row is a fan centre: P* = 4672 + P, and curP keeps the shifted value,
      // so the next row (first neighbour) never matches and is always written in full.
      const int32_t p = (cur_p == marker) ? t.patch + vocab::fan_patch_begin : t.patch;
      codes.push_back(p);
      codes.push_back(t.block);
      codes.push_back(t.offset);
      cur_p = p;
      cur_b = t.block;
    }
  };
  for (const Fan& fan : fans) {
    emit_row(fan.centre);
    for (int32_t v : fan.path) emit_row(v);
    cur_p = marker;
    cur_b = marker;
  }
  return codes;
}

Result<Serialization> serialize(const GridMesh& mesh) {
  for (size_t i = 0; i < mesh.vertices.size(); ++i) {
    for (int32_t k : mesh.vertices[i]) {
      if (k < 0 || k >= vocab::quant_levels) {
        return input_error("grid vertex " + std::to_string(i) + " is outside [0, 511]");
      }
    }
  }
  MM_ASSIGN_OR_RETURN(FanTraversal traversal, build_fans(mesh));
  Serialization out;
  out.tokens = emit_tokens(mesh, traversal.fans);
  out.stats.vertices = mesh.vertices.size();
  for (const Fan& fan : traversal.fans) out.stats.faces += fan.path.size() - 1;
  out.stats.fans = traversal.fans.size();
  out.stats.tokens = out.tokens.size();
  out.stats.dropped_faces = traversal.dropped_faces;
  out.fans = std::move(traversal.fans);
  return out;
}

Result<Tokenization> tokenize(const Mesh& mesh, TokenizeMode mode) {
  Tokenization out;
  if (mode == TokenizeMode::raw) {
    MM_ASSIGN_OR_RETURN(out.mesh, quantize_mesh(mesh));
    out.vertex_map.resize(mesh.vertices.size());
    std::iota(out.vertex_map.begin(), out.vertex_map.end(), 0);
    out.face_source.resize(mesh.faces.size());
    std::iota(out.face_source.begin(), out.face_source.end(), 0);
    out.preprocess.input_vertices = mesh.vertices.size();
    out.preprocess.input_faces = mesh.faces.size();
  } else {
    const PreprocessFrame frame =
        mode == TokenizeMode::deepmesh ? PreprocessFrame::normalize : PreprocessFrame::given;
    MM_ASSIGN_OR_RETURN(PreprocessedMesh pre, deepmesh_preprocess(mesh, frame));
    out.mesh = std::move(pre.mesh);
    out.vertex_map = std::move(pre.vertex_map);
    out.face_source = std::move(pre.face_source);
    out.preprocess = pre.report;
  }
  MM_ASSIGN_OR_RETURN(out.serialization, serialize(out.mesh));
  out.serialization.stats.dropped_faces += out.preprocess.dropped_faces;
  return out;
}

}  // namespace mm
