#include "core/codec/draco_codec.h"

#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <new>
#include <string>
#include <string_view>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/base/status_macros.h"
#include "draco/attributes/geometry_attribute.h"
#include "draco/attributes/point_attribute.h"
#include "draco/compression/config/compression_shared.h"
#include "draco/compression/decode.h"
#include "draco/compression/encode.h"
#include "draco/core/decoder_buffer.h"
#include "draco/core/encoder_buffer.h"
#include "draco/core/status.h"
#include "draco/mesh/mesh.h"

namespace rigless {
namespace {

// The one boundary where Draco's status becomes absl's: `code` says whose fault
// a failure is (the caller's bytes or our encoder), `context` what we were doing.
absl::Status FromDraco(const draco::Status& status, absl::StatusCode code,
                       absl::string_view context) {
  if (status.ok()) return absl::OkStatus();
  return absl::Status(code, absl::StrCat(context, ": ", status.error_msg_string()));
}

absl::Status ValidateOptions(const DracoOptions& options) {
  if (options.position_quantization_bits < 0 || options.position_quantization_bits > 30) {
    return absl::InvalidArgumentError(
        absl::StrFormat("DracoOptions.position_quantization_bits is %d; allowed are 1..30, or "
                        "0 for unquantised float32 positions",
                        options.position_quantization_bits));
  }
  if (options.compression_level < 0 || options.compression_level > 10) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "DracoOptions.compression_level is %d; allowed are 0..10", options.compression_level));
  }
  return absl::OkStatus();
}

absl::Status ValidateMeshForEncoding(const Mesh& mesh, const DracoOptions& options) {
  const int n = mesh.num_vertices();
  if (n == 0) {
    return absl::InvalidArgumentError("cannot Draco-encode a mesh with no vertices");
  }
  for (int i = 0; i < n; ++i) {
    if (!mesh.vertices.row(i).allFinite()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("cannot Draco-encode: vertex %d has a non-finite coordinate (%g, %g, %g)",
                          i, mesh.vertices(i, 0), mesh.vertices(i, 1), mesh.vertices(i, 2)));
    }
  }
  // Draco quantises over the bounding box in float: an extent past FLT_MAX (coordinates
  // near ±1.7e38 of both signs) makes its quantiser produce symbols that crash its entropy
  // coder (found by fuzz/mesh_fuzzer), so such a mesh is refused here.
  if (options.position_quantization_bits > 0) {
    const Eigen::RowVector3f extent =
        mesh.vertices.colwise().maxCoeff() - mesh.vertices.colwise().minCoeff();
    for (int axis = 0; axis < 3; ++axis) {
      if (!std::isfinite(extent[axis])) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "cannot Draco-encode with quantisation: the mesh's extent along %c overflows "
            "float32 (from %g to %g)",
            "xyz"[axis], mesh.vertices.col(axis).minCoeff(), mesh.vertices.col(axis).maxCoeff()));
      }
    }
  }
  for (int f = 0; f < mesh.num_faces(); ++f) {
    for (int c = 0; c < 3; ++c) {
      const int32_t v = mesh.faces(f, c);
      if (v < 0 || v >= n) {
        return absl::InvalidArgumentError(
            absl::StrFormat("cannot Draco-encode: face %d refers to vertex %d, but the mesh has "
                            "%d vertices",
                            f, v, n));
      }
    }
  }
  if (options.method == DracoMethod::kEdgebreaker && mesh.num_faces() == 0) {
    return absl::InvalidArgumentError(
        "cannot Draco-encode a mesh without faces with the edgebreaker method");
  }
  // Draco's sequential decoder rejects meshes with more points than face
  // corners (a sanity check against corrupt headers); refuse to write bytes
  // that no Draco decoder will read.
  if (options.method == DracoMethod::kSequential &&
      static_cast<int64_t>(n) > 3 * static_cast<int64_t>(mesh.num_faces())) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "cannot Draco-encode a mesh with %d vertices and only %d faces: Draco needs at most "
        "3 vertices per face (remove unused vertices)",
        n, mesh.num_faces()));
  }
  return absl::OkStatus();
}

// Reads the decoded mesh into a rigless::Mesh, checking everything the decoder
// leaves to its caller (attribute shape, index ranges).
absl::StatusOr<Mesh> FromDracoMesh(const draco::Mesh& dm) {
  const draco::PointAttribute* pos = dm.GetNamedAttribute(draco::GeometryAttribute::POSITION);
  if (pos == nullptr) {
    return absl::InvalidArgumentError("Draco mesh has no POSITION attribute");
  }
  if (pos->num_components() != 3) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "Draco mesh POSITION attribute has %d components; rigless needs 3 (x, y, z)",
        pos->num_components()));
  }
  constexpr uint64_t kMaxIndex = std::numeric_limits<int32_t>::max();
  const uint64_t num_points = dm.num_points();
  const uint64_t num_faces = dm.num_faces();
  if (num_points > kMaxIndex || num_faces > kMaxIndex) {
    return absl::InvalidArgumentError(
        absl::StrFormat("Draco mesh has %d points and %d faces; at most %d of each are supported",
                        num_points, num_faces, kMaxIndex));
  }
  if (num_points == 0) {
    return absl::InvalidArgumentError("Draco mesh has no points");
  }

  Mesh mesh;
  mesh.vertices.resize(static_cast<Eigen::Index>(num_points), 3);
  const bool contiguous_float =
      pos->is_mapping_identity() && pos->data_type() == draco::DT_FLOAT32 &&
      pos->byte_stride() == 3 * sizeof(float) && pos->byte_offset() == 0 &&
      pos->size() >= num_points && pos->buffer()->data_size() >= num_points * 3 * sizeof(float);
  if (contiguous_float) {
    pos->buffer()->Read(0, mesh.vertices.data(), num_points * 3 * sizeof(float));
  } else {
    for (uint32_t i = 0; i < num_points; ++i) {
      const draco::AttributeValueIndex avi = pos->mapped_index(draco::PointIndex(i));
      if (avi.value() >= pos->size()) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "Draco mesh point %d maps to position %d of %d", i, avi.value(), pos->size()));
      }
      std::array<float, 3> p;
      if (!pos->ConvertValue<float, 3>(avi, p.data())) {
        return absl::InvalidArgumentError(
            absl::StrFormat("Draco mesh position of point %d cannot be converted to float", i));
      }
      mesh.vertices.row(i) << p[0], p[1], p[2];
    }
  }

  mesh.faces.resize(static_cast<Eigen::Index>(num_faces), 3);
  for (uint32_t f = 0; f < num_faces; ++f) {
    const draco::Mesh::Face& face = dm.face(draco::FaceIndex(f));
    for (int c = 0; c < 3; ++c) {
      const uint32_t v = face[c].value();
      if (v >= num_points) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "Draco mesh face %d refers to point %d, but the mesh has %d points", f, v, num_points));
      }
      mesh.faces(f, c) = static_cast<int32_t>(v);
    }
  }
  return mesh;
}

std::unique_ptr<draco::Mesh> ToDracoMesh(const Mesh& mesh) {
  const int n = mesh.num_vertices();
  auto dm = std::make_unique<draco::Mesh>();
  dm->set_num_points(static_cast<uint32_t>(n));
  draco::GeometryAttribute position;
  position.Init(draco::GeometryAttribute::POSITION, nullptr, 3, draco::DT_FLOAT32,
                /*normalized=*/false, 3 * sizeof(float), 0);
  // Identity mapping: point i is vertex i, the property the round trip keeps.
  const int att_id =
      dm->AddAttribute(position, /*identity_mapping=*/true, static_cast<uint32_t>(n));
  dm->attribute(att_id)->buffer()->Write(0, mesh.vertices.data(),
                                         static_cast<size_t>(n) * 3 * sizeof(float));
  dm->SetNumFaces(static_cast<size_t>(mesh.num_faces()));
  for (int f = 0; f < mesh.num_faces(); ++f) {
    dm->SetFace(draco::FaceIndex(f),
                {draco::PointIndex(mesh.faces(f, 0)), draco::PointIndex(mesh.faces(f, 1)),
                 draco::PointIndex(mesh.faces(f, 2))});
  }
  return dm;
}

absl::StatusOr<std::string> EncodeWithDraco(const draco::Mesh& dm, const DracoOptions& options,
                                            bool compress_connectivity) {
  draco::Encoder encoder;
  if (options.position_quantization_bits > 0) {
    encoder.SetAttributeQuantization(draco::GeometryAttribute::POSITION,
                                     options.position_quantization_bits);
  }
  const int speed = 10 - options.compression_level;
  encoder.SetSpeedOptions(speed, speed);
  if (options.method == DracoMethod::kSequential) {
    encoder.SetEncodingMethod(draco::MESH_SEQUENTIAL_ENCODING);
    // Delta + entropy code the face indices instead of storing them raw; the
    // order of faces and corners is the same either way.
    encoder.options().SetGlobalBool("compress_connectivity", compress_connectivity);
  } else {
    encoder.SetEncodingMethod(draco::MESH_EDGEBREAKER_ENCODING);
  }
  draco::EncoderBuffer buffer;
  RIGLESS_RETURN_IF_ERROR(
      FromDraco(encoder.EncodeMeshToBuffer(dm, &buffer), absl::StatusCode::kInternal,
                absl::StrFormat("Draco failed to encode a mesh with %d points and "
                                "%d faces",
                                dm.num_points(), dm.num_faces())));
  return std::string(buffer.data(), buffer.size());
}

// Checks the round-trip contract of the header on freshly encoded bytes.
absl::Status VerifyRoundTrip(const Mesh& mesh, const DracoOptions& options,
                             const std::string& bytes) {
  absl::StatusOr<Mesh> decoded = DecodeDraco(bytes);
  if (!decoded.ok()) return decoded.status();
  if (decoded->num_vertices() != mesh.num_vertices() || decoded->faces != mesh.faces) {
    return absl::InternalError(
        absl::StrFormat("decoded %d vertices and %d faces, or faces in another order",
                        decoded->num_vertices(), decoded->num_faces()));
  }
  const float extent =
      (mesh.vertices.colwise().maxCoeff() - mesh.vertices.colwise().minCoeff()).maxCoeff();
  const float bound = options.position_quantization_bits == 0
                          ? 0.0f
                          : extent / std::ldexp(1.0f, options.position_quantization_bits);
  const float error = (decoded->vertices - mesh.vertices).cwiseAbs().maxCoeff();
  if (!(error <= bound)) {
    return absl::InternalError(absl::StrFormat(
        "decoded positions are off by %g, more than the quantisation bound %g", error, bound));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<std::string> EncodeDraco(const Mesh& mesh, const DracoOptions& options) {
  RIGLESS_RETURN_IF_ERROR(ValidateOptions(options));
  RIGLESS_RETURN_IF_ERROR(ValidateMeshForEncoding(mesh, options));
  const std::unique_ptr<draco::Mesh> dm = ToDracoMesh(mesh);

  if (options.method == DracoMethod::kEdgebreaker) {
    return EncodeWithDraco(*dm, options, /*compress_connectivity=*/false);
  }
  // Draco 1.5.5's sequential encoder writes compressed face indices that its
  // own decoder sometimes rejects (regular grids with 256 or more vertices,
  // e.g. a torus; google/draco #1013 reports sequential-encoding bugs fixed only
  // in 1.5.7), and on randomly ordered vertices they are larger than raw
  // indices. On real meshes they are 35-65% smaller. So both are encoded and
  // the smaller one that decodes back to this mesh is returned: the check costs
  // one or two decodes and is what makes the round-trip contract hold.
  RIGLESS_ASSIGN_OR_RETURN(std::string raw,
                           EncodeWithDraco(*dm, options, /*compress_connectivity=*/false));
  if (options.compression_level > 0) {
    RIGLESS_ASSIGN_OR_RETURN(std::string compressed,
                             EncodeWithDraco(*dm, options, /*compress_connectivity=*/true));
    if (compressed.size() < raw.size() && VerifyRoundTrip(mesh, options, compressed).ok()) {
      return compressed;
    }
  }
  const absl::Status raw_check = VerifyRoundTrip(mesh, options, raw);
  if (!raw_check.ok()) {
    return absl::InternalError(absl::StrCat(
        "Draco's sequential encoding of a mesh with ", mesh.num_vertices(), " vertices and ",
        mesh.num_faces(), " faces does not decode back to it: ", raw_check.message()));
  }
  return raw;
}

absl::StatusOr<Mesh> DecodeDraco(std::string_view bytes) {
  if (bytes.empty()) {
    return absl::InvalidArgumentError("Draco input is empty (0 bytes)");
  }
  draco::DecoderBuffer buffer;
  buffer.Init(bytes.data(), bytes.size());
  const std::string size_note = absl::StrFormat("Draco input of %d bytes", bytes.size());

  draco::StatusOr<draco::EncodedGeometryType> type =
      draco::Decoder::GetEncodedGeometryType(&buffer);
  RIGLESS_RETURN_IF_ERROR(FromDraco(type.status(), absl::StatusCode::kInvalidArgument,
                                    absl::StrCat(size_note, " is not a Draco bitstream")));
  if (type.value() == draco::POINT_CLOUD) {
    return absl::InvalidArgumentError(
        absl::StrCat(size_note, " holds a Draco point cloud; rigless needs a triangle mesh"));
  }
  if (type.value() != draco::TRIANGULAR_MESH) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s holds Draco geometry type %d; rigless needs a triangle mesh", size_note,
                        static_cast<int>(type.value())));
  }

  draco::Decoder decoder;
  draco::StatusOr<std::unique_ptr<draco::Mesh>> decoded = [&] {
    try {
      return decoder.DecodeMeshFromBuffer(&buffer);
    } catch (const std::bad_alloc&) {
      // A corrupt header can claim more elements than memory holds.
      return draco::StatusOr<std::unique_ptr<draco::Mesh>>(
          draco::Status(draco::Status::DRACO_ERROR, "sizes in the header exceed memory"));
    }
  }();
  RIGLESS_RETURN_IF_ERROR(FromDraco(decoded.status(), absl::StatusCode::kInvalidArgument,
                                    absl::StrCat(size_note, " is truncated or corrupt")));
  if (decoded.value() == nullptr) {
    return absl::InvalidArgumentError(absl::StrCat(size_note, " decoded to no mesh"));
  }
  absl::StatusOr<Mesh> mesh = FromDracoMesh(*decoded.value());
  if (!mesh.ok()) {
    return absl::Status(mesh.status().code(),
                        absl::StrCat(size_note, ": ", mesh.status().message()));
  }
  return mesh;
}

}  // namespace rigless
