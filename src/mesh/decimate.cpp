#include "meshmosaic/mesh/decimate.h"

// OpenMesh's VectorT leaves its coordinates uninitialised by design (see assemble.cpp).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>
#include <OpenMesh/Core/System/omstream.hh>
#include <OpenMesh/Tools/Decimater/DecimaterT.hh>
#include <OpenMesh/Tools/Decimater/ModNormalFlippingT.hh>
#include <OpenMesh/Tools/Decimater/ModQuadricT.hh>

#include <vector>

namespace mm {

namespace {
using DecimationMesh = OpenMesh::TriMesh_ArrayKernelT<OpenMesh::DefaultTraitsDouble>;
}  // namespace

Decimated decimate_with_border_locked(const Mesh& mesh, size_t target_faces) {
  Decimated out;
  out.mesh.vertices = mesh.vertices;
  out.mesh.faces = mesh.faces;
  if (mesh.faces.size() <= target_faces) return out;

  DecimationMesh m;
  std::vector<DecimationMesh::VertexHandle> handles;  // (n_vertices)
  handles.reserve(mesh.vertices.size());
  for (const Vec3& v : mesh.vertices) handles.push_back(m.add_vertex(DecimationMesh::Point(v.x(), v.y(), v.z())));
  {
    omerr().disable();  // add_face reports a complex edge on stderr; we answer it below
    bool manifold = true;
    for (const Face& f : mesh.faces)
      if (!m.add_face(handles[f[0]], handles[f[1]], handles[f[2]]).is_valid()) {
        manifold = false;
        break;
      }
    omerr().enable();
    if (!manifold) return out;
  }
  m.request_vertex_status();
  m.request_edge_status();
  m.request_face_status();
  m.request_face_normals();
  m.update_face_normals();
  for (const auto vh : m.vertices())
    if (m.is_boundary(vh)) m.status(vh).set_locked(true);

  OpenMesh::Decimater::DecimaterT<DecimationMesh> decimater(m);
  OpenMesh::Decimater::ModQuadricT<DecimationMesh>::Handle quadric;
  OpenMesh::Decimater::ModNormalFlippingT<DecimationMesh>::Handle normal_flipping;
  decimater.add(quadric);
  decimater.add(normal_flipping);
  decimater.module(quadric).unset_max_err();  // no error bound: the face count decides
  if (!decimater.initialize()) return out;
  decimater.decimate_to_faces(0, target_faces);
  m.garbage_collection();

  out.mesh.vertices.clear();
  out.mesh.faces.clear();
  out.mesh.vertices.reserve(m.n_vertices());
  for (const auto vh : m.vertices()) {
    const DecimationMesh::Point& p = m.point(vh);
    out.mesh.vertices.emplace_back(p[0], p[1], p[2]);
  }
  out.mesh.faces.reserve(m.n_faces());
  for (const auto fh : m.faces()) {
    Face face;
    int c = 0;
    for (const auto vh : m.fv_range(fh)) face[c++] = vh.idx();
    out.mesh.faces.push_back(face);
  }
  out.decimated = true;
  return out;
}

}  // namespace mm
