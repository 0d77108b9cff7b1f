// Draco .drc: decoded with the Draco library; written losslessly (sequential encoding, no
// quantization) at float32 precision.
#include <draco/compression/decode.h>
#include <draco/compression/encode.h>
#include <draco/mesh/mesh.h>

#include <string>

#include "io_common.h"

namespace mm::mesh_io {

Status read_drc(const std::string& path, std::string_view data, Mesh& mesh, const ReadOptions& options) {
  draco::DecoderBuffer buffer;
  buffer.Init(data.data(), data.size());
  auto type = draco::Decoder::GetEncodedGeometryType(&buffer);
  if (!type.ok()) return input_error(path + ": not a Draco file: " + type.status().error_msg_string());
  if (type.value() != draco::TRIANGULAR_MESH) return input_error(path + ": Draco file holds a point cloud, not a mesh");
  draco::Decoder decoder;
  auto decoded = decoder.DecodeMeshFromBuffer(&buffer);
  if (!decoded.ok()) return input_error(path + ": corrupt Draco file: " + decoded.status().error_msg_string());
  const std::unique_ptr<draco::Mesh> dm = std::move(decoded).value();
  const draco::PointAttribute* position = dm->GetNamedAttribute(draco::GeometryAttribute::POSITION);
  if (!position || position->num_components() < 3) return input_error(path + ": Draco mesh has no 3D positions");
  if (dm->num_points() > options.max_elements || dm->num_faces() > options.max_elements)
    return input_error(path + ": too many elements");
  mesh.vertices.resize(dm->num_points());
  for (draco::PointIndex i(0); i < dm->num_points(); ++i) {
    double xyz[3] = {0, 0, 0};
    if (!position->ConvertValue<double, 3>(position->mapped_index(i), xyz))
      return input_error(path + ": cannot read Draco position " + std::to_string(i.value()));
    mesh.vertices[i.value()] = Vec3(xyz[0], xyz[1], xyz[2]);
  }
  mesh.faces.resize(dm->num_faces());
  for (draco::FaceIndex f(0); f < dm->num_faces(); ++f) {
    const draco::Mesh::Face& face = dm->face(f);
    for (int c = 0; c < 3; ++c) mesh.faces[f.value()][c] = static_cast<int32_t>(face[c].value());
  }
  return {};
}

Result<std::string> write_drc(const Mesh& mesh) {
  draco::Mesh dm;
  dm.set_num_points(static_cast<uint32_t>(mesh.vertices.size()));
  draco::GeometryAttribute attribute;
  attribute.Init(draco::GeometryAttribute::POSITION, nullptr, 3, draco::DT_FLOAT32, false, sizeof(float) * 3, 0);
  const int id = dm.AddAttribute(attribute, true, static_cast<uint32_t>(mesh.vertices.size()));
  for (size_t i = 0; i < mesh.vertices.size(); ++i) {
    const float xyz[3] = {static_cast<float>(mesh.vertices[i][0]), static_cast<float>(mesh.vertices[i][1]),
                          static_cast<float>(mesh.vertices[i][2])};
    dm.attribute(id)->SetAttributeValue(draco::AttributeValueIndex(static_cast<uint32_t>(i)), xyz);
  }
  dm.SetNumFaces(mesh.faces.size());
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    draco::Mesh::Face face;
    for (int c = 0; c < 3; ++c) face[c] = draco::PointIndex(static_cast<uint32_t>(mesh.faces[f][c]));
    dm.SetFace(draco::FaceIndex(static_cast<uint32_t>(f)), face);
  }
  draco::Encoder encoder;
  encoder.SetEncodingMethod(draco::MESH_SEQUENTIAL_ENCODING);
  draco::EncoderBuffer buffer;
  const draco::Status status = encoder.EncodeMeshToBuffer(dm, &buffer);
  if (!status.ok()) return internal_error("Draco encoding failed: " + status.error_msg_string());
  return std::string(buffer.data(), buffer.size());
}

}  // namespace mm::mesh_io
