// Simplification with the border held fixed: OpenMesh's quadric decimater (Garland-Heckbert
// error quadrics, OpenMesh/Tools/Decimater) on a mesh whose border vertices (those on an edge with
// one face) are locked. The border's vertices and edges come out exactly as they went in, so a
// decimated patch still shares every border vertex with a neighbour decimated the same way.
#pragma once

#include <cstddef>

#include "meshmosaic/mesh/mesh.h"

namespace mm {

struct Decimated {
  Mesh mesh;
  bool decimated = false;  // false: the mesh came back as it was (not 2-manifold, or already small enough)
};

// Collapses edges, least quadric error first, until at most `target_faces` faces remain or no
// collapse is allowed (locked border, a collapse that would flip a face normal or break the
// topology). Faces keep their winding; vertices no face uses are dropped. A mesh OpenMesh cannot
// hold (a non-manifold edge or vertex) is returned unchanged. Face colours are dropped.
Decimated decimate_with_border_locked(const Mesh& mesh, size_t target_faces);

}  // namespace mm
