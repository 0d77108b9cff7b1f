// Draco .drc: decoded with the Draco library within a budget set by the file size (io.h);
// written losslessly (sequential encoding, no quantization) at float32 precision.
#include <draco/compression/decode.h>
#include <draco/compression/encode.h>
#include <draco/compression/mesh/mesh_edgebreaker_decoder.h>
#include <draco/compression/mesh/mesh_sequential_decoder.h>
#include <draco/core/varint_decoding.h>
#include <draco/mesh/mesh.h>

#include <algorithm>
#include <string>
#include <type_traits>

#include "io_common.h"

namespace mm::mesh_io {

namespace {

bool is_numeric(draco::DataType t) { return t >= draco::DT_INT8 && t <= draco::DT_FLOAT64; }

// Draco's decoders size their tables from the counts a file declares, and entropy-coded
// connectivity can declare a billion faces in a few bytes. This decoder checks the declared
// counts against `budget` (bytes of decoded faces and attribute values) before anything is
// allocated from them: the connectivity counts are peeked before the connectivity is decoded,
// the attribute sizes once their descriptors are read and before their values are.
template <class Base>
class BoundedDecoder : public Base {
 public:
  explicit BoundedDecoder(uint64_t budget) : budget_(budget) {}
  const std::string& refusal() const { return refusal_; }

 protected:
  bool DecodeConnectivity() override {
    uint64_t faces = 0, vertices = 0;
    if (peek_counts(faces, vertices) && 12 * (faces + vertices) > budget_) {
      refusal_ = "Draco file declares " + std::to_string(faces) + " faces and " + std::to_string(vertices) +
                 " vertices, more than its size allows";
      return false;
    }
    return Base::DecodeConnectivity();  // a short or malformed count is Draco's to report
  }

  bool DecodeAllAttributes() override {
    const draco::PointCloud* pc = this->point_cloud();
    uint64_t bytes = 12 * static_cast<uint64_t>(this->mesh()->num_faces());
    for (int32_t i = 0; i < pc->num_attributes(); ++i) {
      const draco::PointAttribute* a = pc->attribute(i);
      if (a == nullptr) continue;
      if (a->attribute_type() == draco::GeometryAttribute::POSITION && !is_numeric(a->data_type())) {
        refusal_ = "Draco position attribute is not numeric";
        return false;
      }
      const uint64_t stride = static_cast<uint64_t>(std::max(0, draco::DataTypeLength(a->data_type()))) *
                              static_cast<uint64_t>(a->num_components());
      bytes += stride * pc->num_points();
      if (bytes > budget_) {
        refusal_ = "Draco file declares " + std::to_string(pc->num_points()) + " points with " +
                   std::to_string(pc->num_attributes()) + " attributes, more than its size allows";
        return false;
      }
    }
    return Base::DecodeAllAttributes();
  }

 private:
  // The counts at the head of the connectivity (Draco bitstream 1.x-2.2), without consuming them.
  bool peek_counts(uint64_t& faces, uint64_t& vertices) {
    draco::DecoderBuffer peek = *this->buffer();
    const uint16_t version = this->bitstream_version();
    const auto count = [&](bool fixed, uint64_t& out) {
      uint32_t v = 0;
      const bool ok = fixed ? peek.Decode(&v) : draco::DecodeVarint(&v, &peek);
      out = v;
      return ok;
    };
    if constexpr (std::is_same_v<Base, draco::MeshSequentialDecoder>) {
      const bool fixed = version < DRACO_BITSTREAM_VERSION(2, 2);
      return count(fixed, faces) && count(fixed, vertices);  // faces, points
    } else {
      const bool fixed = version < DRACO_BITSTREAM_VERSION(2, 0);
      uint64_t skipped = 0, split_symbols = 0, symbols = 0;
      uint8_t n_attribute_data = 0;
      if (version < DRACO_BITSTREAM_VERSION(2, 2) && !count(fixed, skipped)) return false;  // new vertices
      if (!count(fixed, vertices) || !count(fixed, faces) || !peek.Decode(&n_attribute_data) ||
          !count(fixed, symbols) || !count(fixed, split_symbols))
        return false;
      vertices += split_symbols;  // each split symbol adds a vertex to the decoder's tables
      return true;
    }
  }

  uint64_t budget_;
  std::string refusal_;
};

template <class Decoder>
Status decode(const std::string& path, draco::DecoderBuffer& buffer, uint64_t budget, draco::Mesh& out) {
  BoundedDecoder<Decoder> decoder(budget);
  const draco::DecoderOptions options;
  const draco::Status status = decoder.Decode(options, &buffer, &out);
  if (!decoder.refusal().empty()) return input_error(path + ": " + decoder.refusal());
  if (!status.ok()) return input_error(path + ": corrupt Draco file: " + status.error_msg_string());
  return {};
}

}  // namespace

Status read_drc(const std::string& path, std::string_view data, Mesh& mesh, const ReadOptions& options) {
  return decode_draco(path, data, -1, mesh, options);
}

Status decode_draco(const std::string& path, std::string_view data, int position_id, Mesh& mesh,
                    const ReadOptions& options) {
  draco::DecoderBuffer buffer;
  buffer.Init(data.data(), data.size());
  draco::DecoderBuffer header_buffer = buffer;
  draco::DracoHeader header;
  const draco::Status header_status = draco::PointCloudDecoder::DecodeHeader(&header_buffer, &header);
  if (!header_status.ok()) return input_error(path + ": not a Draco file: " + header_status.error_msg_string());
  if (header.encoder_type != draco::TRIANGULAR_MESH)
    return input_error(path + ": Draco file holds a point cloud, not a mesh");
  const uint64_t budget = kDracoDecodedBytesPerFileByte * data.size() + kDracoDecodedBytesSlack;
  draco::Mesh dm;
  if (header.encoder_method == draco::MESH_SEQUENTIAL_ENCODING) {
    MM_RETURN_IF_ERROR(decode<draco::MeshSequentialDecoder>(path, buffer, budget, dm));
  } else if (header.encoder_method == draco::MESH_EDGEBREAKER_ENCODING) {
    MM_RETURN_IF_ERROR(decode<draco::MeshEdgebreakerDecoder>(path, buffer, budget, dm));
  } else {
    return input_error(path + ": Draco file uses unknown encoding method " + std::to_string(header.encoder_method));
  }
  const draco::PointAttribute* position = position_id < 0
                                              ? dm.GetNamedAttribute(draco::GeometryAttribute::POSITION)
                                              : dm.GetAttributeByUniqueId(static_cast<uint32_t>(position_id));
  if (!position || position->num_components() < 3) return input_error(path + ": Draco mesh has no 3D positions");
  // ConvertValue reads the stored type as is: a bool attribute would be loaded as bool.
  if (!is_numeric(position->data_type())) return input_error(path + ": Draco position attribute is not numeric");
  if (dm.num_points() > options.max_elements || dm.num_faces() > options.max_elements)
    return input_error(path + ": too many elements");
  mesh.vertices.resize(dm.num_points());
  for (draco::PointIndex i(0); i < dm.num_points(); ++i) {
    double xyz[3] = {0, 0, 0};
    if (!position->ConvertValue<double, 3>(position->mapped_index(i), xyz))
      return input_error(path + ": cannot read Draco position " + std::to_string(i.value()));
    mesh.vertices[i.value()] = Vec3(xyz[0], xyz[1], xyz[2]);
  }
  mesh.faces.resize(dm.num_faces());
  for (draco::FaceIndex f(0); f < dm.num_faces(); ++f) {
    const draco::Mesh::Face& face = dm.face(f);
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
