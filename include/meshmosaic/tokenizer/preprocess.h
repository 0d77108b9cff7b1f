// DeepMesh's training-side preprocessing (spec A.5, `process_mesh` at 9 bits followed by
// `to_mesh(transpose=True)`): it fixes which vertices exist and the vertex and face order the
// serializer sees, so it is part of the token language and must match bit for bit.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "meshmosaic/core/status.h"
#include "meshmosaic/mesh/mesh.h"
#include "meshmosaic/tokenizer/vocab.h"

namespace mm {

// A triangle mesh on the 512^3 grid, in the frame the serializer reads (column 0 = x of the
// tokens). Its float positions are undiscretize(k), the float32 cell centres.
struct GridMesh {
  std::vector<GridCoord> vertices;  // (n_vertices, 3), each in [0, 511]
  std::vector<Face> faces;          // (n_faces, 3)

  size_t n_vertices() const { return vertices.size(); }
  size_t n_faces() const { return faces.size(); }
};

// Float mesh of the cell centres (float32 values held in double).
Mesh to_float_mesh(const GridMesh& grid);

enum class PreprocessFrame {
  // All of A.5: permute (x,y,z) -> (z,x,y), centre the bounding box, scale the longest side to
  // [-0.95, 0.95], quantize, ... Any input frame.
  normalize,
  // A.5 without steps 2-4 (centring, scaling): the caller has already put the mesh into the
  // frame the tokens live in (a local [-0.95, 0.95] patch frame). Permutation, quantization,
  // merging, sorting, cleaning and the transpose back are kept, so the vertex and face order is
  // the one training data had.
  given,
};

struct PreprocessReport {
  size_t input_vertices = 0;
  size_t input_faces = 0;
  size_t merged_vertices = 0;        // input vertices that fell into an already used cell (step 6)
  size_t dropped_faces = 0;          // faces left with a repeated vertex after merging (step 9)
  size_t unreferenced_vertices = 0;  // distinct cells no remaining face uses (step 11)
};

struct PreprocessedMesh {
  GridMesh mesh;                       // the mesh handed to the serializer (file frame again)
  std::vector<int32_t> vertex_map;     // (input_vertices): output vertex, or -1 when dropped
  std::vector<int32_t> face_source;    // (n_faces): input face each output face comes from
  PreprocessReport report;
};

// Errors (bad_input): a face index out of range, a non-finite coordinate.
// Duplicate faces are kept (DeepMesh keeps them); faces whose corners merged are dropped.
Result<PreprocessedMesh> deepmesh_preprocess(const Mesh& mesh,
                                             PreprocessFrame frame = PreprocessFrame::normalize);

// Quantization only (the --no-preprocess path): every vertex is discretized at 512, vertex and
// face order and indices are kept as they are, nothing is merged or dropped. Errors: a face index
// out of range, a non-finite coordinate.
Result<GridMesh> quantize_mesh(const Mesh& mesh);

}  // namespace mm
