// Boundary loops of a triangle mesh, and the strip of triangles that closes the gap between two
// loops running side by side (a seam where two pieces of surface were made apart).
#pragma once

#include <cstdint>
#include <vector>

#include "meshmosaic/mesh/mesh.h"

namespace mm {

// The mesh's border as closed loops of vertex indices: each border edge (an edge with one face)
// once, in the direction its face runs it. A vertex where several loops meet appears in each;
// where the border is not a set of loops (a non-manifold edge), what remains after the closed
// loops is left out. Loops in order of their lowest border edge.
std::vector<std::vector<int32_t>> boundary_loops(const Mesh& mesh);

// Adds to `mesh` the strip of triangles between loops `a` and `b` (vertex indices into `mesh`,
// both closed, neither repeating a vertex), so that every edge of both loops gets one more face
// and every new edge has two. The loops are aligned first: `b` is reversed when it runs against
// `a`, and the strip starts at the vertex of `b` nearest to `a`; then it advances along whichever
// loop gives the shorter new edge (the greedy contour stitching of Christiansen and Sederberg).
// Adds a.size() + b.size() faces, wound like the faces along `a` when `a` is a loop of
// boundary_loops (each of its edges run against its face's direction).
void zip_loops(Mesh& mesh, const std::vector<int32_t>& a, const std::vector<int32_t>& b);

}  // namespace mm
