// Mesh -> DeepMesh tokens: the fan traversal (spec A.6) and the token state machine (A.7), plus
// the three entry points the pipeline uses. Output is bit-identical to DeepMesh's
// `serialize(mesh)`: no BOS, no EOS.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "meshmosaic/core/status.h"
#include "meshmosaic/mesh/mesh.h"
#include "meshmosaic/tokenizer/preprocess.h"
#include "meshmosaic/tokenizer/vocab.h"

namespace mm {

// One triangle fan: faces (centre, path[j], path[j+1]) for j = 0 .. path.size() - 2.
struct Fan {
  int32_t centre = -1;
  std::vector<int32_t> path;  // (n_path), vertex indices; may revisit (closed fans end on path[0])
};

struct FanTraversal {
  std::vector<Fan> fans;
  size_t dropped_faces = 0;  // faces with a repeated vertex index: not representable, skipped
};

// A.6 with fix_orient=True, O(F log F): lowest-unvisited-face cursor, argmax-first centre,
// records sorted by (u, v, face), start-vertex rule, first-matching-record walk, orientation table
// where later faces win, face-count degree bookkeeping. Faces with a repeated vertex index are
// skipped (DeepMesh cannot serialize them). Error (bad_input): a face index out of range.
Result<FanTraversal> build_fans(const GridMesh& mesh);

// A.7: the compressed token stream of the fans, with P* opening every fan after the first and
// the first-neighbour-full quirk. Vertex coordinates must lie in [0, 511].
std::vector<Token> emit_tokens(const GridMesh& mesh, const std::vector<Fan>& fans);

struct TokenizeStats {
  size_t vertices = 0;       // of the serialized mesh
  size_t faces = 0;          // serialized triangles
  size_t fans = 0;
  size_t tokens = 0;
  size_t dropped_faces = 0;  // by preprocessing (merged corners) and by the serializer
  double tokens_per_face() const { return faces ? static_cast<double>(tokens) / faces : 0.0; }
};

struct Serialization {
  std::vector<Token> tokens;  // (n_tokens), no BOS/EOS
  std::vector<Fan> fans;
  TokenizeStats stats;
};

// A.6 + A.7 on a grid mesh as it is (its vertex and face order are the token order).
Result<Serialization> serialize(const GridMesh& mesh);

enum class TokenizeMode {
  deepmesh,  // (a) all of A.5, then serialize: any input frame (`meshmosaic-tokenize IN`)
  in_frame,  // (b) A.5 without centring/scaling: mesh already in the local [-0.95, 0.95] frame
  raw,       // (c) quantization only, the mesh's own vertex and face order (--no-preprocess)
};

struct Tokenization {
  Serialization serialization;
  GridMesh mesh;                     // the mesh that was serialized
  std::vector<int32_t> vertex_map;   // (input_vertices): serialized vertex or -1 (identity for raw)
  std::vector<int32_t> face_source;  // (mesh.faces): input face (identity for raw)
  PreprocessReport preprocess;       // zero for raw except input counts
};

// Errors (bad_input): face index out of range, non-finite coordinate.
Result<Tokenization> tokenize(const Mesh& mesh, TokenizeMode mode = TokenizeMode::deepmesh);

}  // namespace mm
