// DeepMesh tokens -> triangles (spec A.8-A.10). Any token sequence decodes without error: what
// cannot form a face is dropped and counted. The post-processing of DeepMesh's sample.py is a
// separate step.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "meshmosaic/mesh/mesh.h"
#include "meshmosaic/tokenizer/vocab.h"

namespace mm {

// sample.py framing (A.8): a leading BOS is dropped, the stream ends before the first id >= EOS
// (4737). Everything else, mid-stream BOS included, is left to the decoder.
struct Framing {
  size_t begin = 0;         // first token of the body
  size_t end = 0;           // one past its last token
  bool had_bos = false;
  bool terminated = false;  // an id >= EOS ended the stream (the last fan is complete)
};
Framing frame_stream(std::span<const Token> stream);

struct DetokenizeOptions {
  // The stream ended on purpose (EOS): its last fan counts as complete. Without it, the last fan
  // is complete only when a P* follows it (a stream cut by a length limit loses nothing else).
  bool stream_terminated = false;
};

struct DetokenizeStats {
  size_t tokens = 0;            // decoded body length
  size_t segments = 0;          // fans found (split at every P*)
  size_t vertices = 0;          // offset tokens, i.e. decoded vertices
  size_t faces = 0;
  size_t dropped_segments = 0;  // segments with fewer than 3 vertices: no face
  size_t dropped_vertices = 0;  // vertices of those segments
  size_t ignored_tokens = 0;    // ids decode_block skips: P* at the tail, BOS, EOS, out of range
  size_t outside_vertices = 0;  // vertices outside [0, 511] (an offset before any block token)
};

struct Detokenized {
  std::vector<GridCoord> corners;      // (n_faces * 3): (centre, n_j, n_j+1) per face, stream order
  std::vector<int32_t> face_fan;       // (n_faces): index of the segment the face came from
  std::vector<uint8_t> face_complete;  // (n_faces): 1 when its fan was closed (next P* or EOS)
  DetokenizeStats stats;

  size_t n_faces() const { return face_fan.size(); }
  // The float32 triangle soup: 3 vertices per face (cell centres), faces (3i, 3i+1, 3i+2).
  Mesh soup() const;
};

// DeepMesh's `deserialize` on a body without framing (A.9): fans start at every P*; per fan the
// decoder state resets to patch 0, block 0; P ids set the patch, B ids the block, every O emits a
// vertex; anything else is skipped. The input is not modified.
Detokenized detokenize(std::span<const Token> tokens, const DetokenizeOptions& options = {});

// frame_stream, then detokenize the body (terminated when an EOS was found).
Detokenized decode_stream(std::span<const Token> stream);

struct PostprocessOptions {
  bool swap_xz = false;          // sample.py's `[:, [2, 1, 0]]`; explicit, off by default
  bool merge_vertices = true;    // equal positions become one vertex (first occurrence order)
  bool unique_faces = true;      // drop faces whose sorted corner triple was already seen
  bool fix_orientation = true;   // consistent winding per component, closed ones outward
};

struct PostprocessReport {
  size_t merged_vertices = 0;     // soup vertices removed by merging
  size_t duplicate_faces = 0;     // faces removed as repeats (either winding)
  size_t degenerate_faces = 0;    // kept faces with a repeated corner (DeepMesh keeps them)
  size_t flipped_faces = 0;       // faces whose winding the orientation fix reversed
  size_t components = 0;          // edge-connected components (through 2-face edges)
  size_t closed_components = 0;
};

struct PostprocessedMesh {
  Mesh mesh;
  std::vector<int32_t> face_source;  // (mesh.faces): the input face each output face comes from
  PostprocessReport report;
};

// A.10 on a decoded soup (or any mesh): optional x/z swap, merge, unique faces, orientation fix.
// Degenerate faces are kept, as DeepMesh does.
PostprocessedMesh postprocess_decoded(const Mesh& mesh, const PostprocessOptions& options = {});

// The orientation fix alone, in place (trimesh's fix_normals is not reproducible bit for bit;
// this is our own rule). Faces joined by edges that exactly two non-degenerate faces share form
// a component. A breadth-first walk from its lowest face makes the winding consistent; the
// component then keeps the winding most of its faces had (ties: its lowest face's). A closed
// component (each of its edges shared by exactly two of its faces) with negative signed volume
// is flipped whole. Degenerate faces are left as they are. Returns the number of faces flipped.
size_t fix_orientation(Mesh& mesh, size_t* n_components = nullptr, size_t* n_closed = nullptr);

}  // namespace mm
