#include "core/io/mesh_io.h"

#include <Eigen/Geometry>
#include <OpenMesh/Core/IO/MeshIO.hh>
#include <OpenMesh/Core/IO/exporter/BaseExporter.hh>
#include <OpenMesh/Core/IO/importer/BaseImporter.hh>
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/synchronization/mutex.h"

namespace rigless {
namespace {

namespace omio = OpenMesh::IO;

// OpenMesh keeps one reader and one writer object per format for the whole
// process, with per-call member state (the PLY reader's element list, the OBJ
// reader's materials), so concurrent calls would corrupt each other.
absl::Mutex& OpenMeshIoMutex() {
  static absl::Mutex mutex;
  return mutex;
}

// The lower-case extension without the dot if it is one we support.
std::optional<std::string> SupportedExtension(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  if (!ext.empty() && ext[0] == '.') ext.erase(0, 1);
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (ext == "obj" || ext == "ply" || ext == "off" || ext == "stl") return ext;
  return std::nullopt;
}

absl::Status UnknownExtension(const std::filesystem::path& path) {
  return absl::InvalidArgumentError(
      absl::StrCat(path.string(), ": unsupported mesh file extension '", path.extension().string(),
                   "'; expected .obj, .ply, .off or .stl (case-insensitive)"));
}

// OpenMesh 9.0's PLY reader loops forever on a header it cannot finish (a truncated one
// without end_header, or a line that sets the stream's failbit such as "element vertex x"):
// found by fuzz/mesh_fuzzer. So the header is checked here first, line by line, against
// what the reader understands: printable ASCII only, "ply", "format <ascii|
// binary_little_endian|binary_big_endian> 1.0", "comment ...",
// "obj_info ...", "element <name> <count>", "property <type> <name>",
// "property list <type> <type> <name>", then "end_header", within the first 1 MiB.
// Returns an empty string when the header is well-formed, else the reason.
std::string PlyHeaderProblem(const std::filesystem::path& path) {
  constexpr size_t kMaxHeaderBytes = size_t{1} << 20;
  std::ifstream in(path, std::ios::binary);
  std::string line;
  size_t bytes = 0;
  for (int number = 1; std::getline(in, line); ++number) {
    bytes += line.size() + 1;
    if (bytes > kMaxHeaderBytes) return "no end_header in the first 1 MiB";
    if (!line.empty() && line.back() == '\r') line.pop_back();
    // A header is ASCII text: a NUL inside "format binary_little_endian 1.0" made the
    // reader's version parse fail, and it spun (fuzz/regressions/mesh/ply-nul-in-format).
    if (std::any_of(line.begin(), line.end(), [](char c) {
          return c != '\t' &&
                 (static_cast<unsigned char>(c) < 0x20 || static_cast<unsigned char>(c) > 0x7e);
        })) {
      return absl::StrCat("header line ", number, ": a byte that is not printable ASCII");
    }
    std::vector<std::string> words;
    std::istringstream split(line);
    for (std::string word; split >> word;) words.push_back(word);
    const std::string keyword = words.empty() ? std::string() : words[0];
    const auto bad = [&](const std::string& what) {
      return absl::StrCat("header line ", number, ": ", what);
    };
    if (number == 1) {
      if (keyword != "ply" || words.size() != 1) return bad("expected 'ply'");
    } else if (keyword == "end_header") {
      return words.size() == 1 ? std::string() : bad("end_header followed by more");
    } else if (keyword == "comment" || keyword == "obj_info") {
      continue;
    } else if (keyword == "format") {
      if (words.size() != 3 ||
          (words[1] != "ascii" && words[1] != "binary_little_endian" &&
           words[1] != "binary_big_endian") ||
          words[2] != "1.0") {
        return bad("expected 'format ascii|binary_little_endian|binary_big_endian 1.0'");
      }
    } else if (keyword == "element") {
      if (words.size() != 3 ||
          !std::all_of(words[2].begin(), words[2].end(), absl::ascii_isdigit) ||
          words[2].size() > 9) {
        return bad("expected 'element <name> <count>'");
      }
    } else if (keyword == "property") {
      const size_t want = words.size() > 1 && words[1] == "list" ? 5 : 3;
      if (words.size() != want) return bad("expected 'property [list <type>] <type> <name>'");
    } else {
      return bad(absl::StrCat("unknown keyword '", keyword.substr(0, 40), "'"));
    }
  }
  return "the header ends before end_header";
}

// OpenMesh 9.0's OBJ reader asserts (aborting the process: Debian builds it with asserts)
// on a face corner without a vertex index, "f /3" (found by fuzz/mesh_fuzzer). So every
// face line is checked here first: at least 3 corners, each "v", "v/t", "v//n" or "v/t/n"
// with v a non-zero integer (negative counts back from the last vertex) and t, n integers.
// Vertex lines are checked too: OpenMesh skips a "v" line whose coordinates do not parse
// ("nan", "inf", "1e999"), so the user saw a bad face further on instead of the line at
// fault. Every "v" line needs 3 finite numbers (what follows them, w or a colour, is
// OpenMesh's to read).
// Returns an empty string when every face and vertex line is well-formed, else the reason.
std::string ObjProblem(const std::filesystem::path& path) {
  const auto integer = [](std::string_view text, bool allow_empty) {
    if (text.empty()) return allow_empty;
    if (text[0] == '-') text.remove_prefix(1);
    return !text.empty() && text.size() <= 10 &&
           std::all_of(text.begin(), text.end(), absl::ascii_isdigit);
  };
  std::ifstream in(path, std::ios::binary);
  std::string line;
  int vertices = 0;
  for (int number = 1; std::getline(in, line); ++number) {
    std::istringstream split(line);
    std::string keyword;
    if (!(split >> keyword)) continue;
    if (keyword == "v") {
      ++vertices;
      for (int axis = 0; axis < 3; ++axis) {
        std::string word;
        double value = 0;
        if (!(split >> word)) {
          return absl::StrCat("line ", number, ": vertex ", vertices, " has ", axis,
                              " coordinates; a vertex needs x, y and z");
        }
        if (!absl::SimpleAtod(word, &value) || !std::isfinite(value)) {
          return absl::StrCat("line ", number, ": vertex ", vertices, " coordinate ",
                              std::string(1, "xyz"[axis]), " is '", word.substr(0, 40),
                              "', not a finite number");
        }
      }
      continue;
    }
    if (keyword != "f") continue;
    int corners = 0;
    for (std::string corner; split >> corner; ++corners) {
      const std::vector<std::string> parts = absl::StrSplit(corner, '/');
      const bool ok = parts.size() <= 3 && integer(parts[0], false) && parts[0] != "0" &&
                      parts[0] != "-0" &&
                      (parts.size() < 2 || integer(parts[1], parts.size() == 3)) &&
                      (parts.size() < 3 || integer(parts[2], false));
      if (!ok) {
        return absl::StrCat("line ", number, ": face corner '", corner.substr(0, 40),
                            "' is not v, v/t, v//n or v/t/n with integer indices");
      }
    }
    if (corners < 3) {
      return absl::StrCat("line ", number, ": a face needs at least 3 corners, found ", corners);
    }
  }
  return std::string();
}

// OpenMesh 9.0's OFF reader trusts the file's counts: it reads the corner count of a face
// into an unsigned int ("-112" becomes 4294967184) and pushes that many vertex handles, and
// it keeps looping over the announced vertices and faces after its stream has failed; a
// 1 KiB file took more than 10 s and gigabytes (found by fuzz/mesh_fuzzer). So the file is
// scanned here first the way read_ascii consumes it: line 1 "[ST][C][N]OFF"; the counts
// "<vertices> <faces> <edges>" (digits only, each below 10^9); per vertex 3 coordinates
// (+3 normal with N, +2 texture coordinates with ST), or with C the coordinates (and
// normal) and the rest of the line (colour, texture coordinates); per face a corner count
// 3..max(3, vertices), then as many vertex indices, and nothing more on its line (face
// colours are not read: OpenMesh would take them for the next face's count). Binary OFF,
// 4OFF and nOFF are rejected. Returns an empty string when the file is well-formed, else
// the reason; indices in range are the importer's check.
class OffScanner {
 public:
  explicit OffScanner(std::istream& in) : in_(in) {}

  // The next whitespace-separated token (empty at the end of the file).
  std::string Token() {
    int c = in_.get();
    while (c != EOF && std::isspace(c)) {
      if (c == '\n') ++line_;
      c = in_.get();
    }
    std::string token;
    while (c != EOF && !std::isspace(c)) {
      if (token.size() < kMaxToken) token.push_back(static_cast<char>(c));
      c = in_.get();
    }
    if (c != EOF) in_.unget();
    return token;
  }
  // Whether anything but whitespace follows on the current line; consumes the line.
  bool RestOfLineHasText() {
    bool text = false;
    for (int c = in_.get(); c != EOF && c != '\n'; c = in_.get()) {
      if (!std::isspace(c)) text = true;
    }
    ++line_;
    return text;
  }
  // The line of the last token.
  int line() const { return line_; }

 private:
  static constexpr size_t kMaxToken = 64;
  std::istream& in_;
  int line_ = 2;  // line 1 is the header
};

// `token` as a count below 10^9 (digits only), or nullopt.
std::optional<uint32_t> OffCount(const std::string& token) {
  if (token.empty() || token.size() > 9 ||
      !std::all_of(token.begin(), token.end(), absl::ascii_isdigit)) {
    return std::nullopt;
  }
  return static_cast<uint32_t>(std::stoul(token));
}

std::string Quoted(const std::string& token) {
  return token.empty() ? std::string("the end of the file")
                       : absl::StrCat("'", token.substr(0, 40), "'");
}

std::string OffProblem(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::string header;
  std::getline(in, header);
  if (!header.empty() && header.back() == '\r') header.pop_back();
  std::vector<std::string> words;
  {
    std::istringstream split(header);
    for (std::string word; split >> word;) words.push_back(word);
  }
  // OpenMesh's prefixes, in its order: ST (texture coordinates), C (colours), N (normals),
  // 4 (homogeneous), n (dimension).
  std::string_view keyword = words.empty() ? std::string_view() : std::string_view(words[0]);
  const auto take = [&](std::string_view prefix) {
    if (keyword.substr(0, prefix.size()) != prefix) return false;
    keyword.remove_prefix(prefix.size());
    return true;
  };
  const bool texcoords = take("ST");
  const bool colors = take("C");
  const bool normals = take("N");
  if (keyword == "4OFF" || keyword == "nOFF" || keyword == "4nOFF") {
    return "line 1: 4OFF and nOFF (homogeneous or n-dimensional) are not supported";
  }
  if (keyword != "OFF") return "line 1: expected '[ST][C][N]OFF'";
  if (words.size() == 2 && words[1] == "BINARY") {
    return "binary OFF is not supported (write it as ASCII OFF, PLY or OBJ)";
  }
  if (words.size() != 1) {
    return "line 1: expected '[ST][C][N]OFF' alone (the counts go on the next line)";
  }

  OffScanner scan(in);
  uint32_t counts[3];
  for (uint32_t& count : counts) {
    const std::string token = scan.Token();
    const std::optional<uint32_t> value = OffCount(token);
    if (!value) {
      return absl::StrCat("line ", scan.line(), ": expected the counts '<vertices> <faces> ",
                          "<edges>' (each 0..999999999), found ", Quoted(token));
    }
    count = *value;
  }
  const uint32_t num_vertices = counts[0];
  const uint32_t num_faces = counts[1];
  const int per_vertex = 3 + (normals ? 3 : 0) + (texcoords && !colors ? 2 : 0);
  for (uint32_t v = 0; v < num_vertices; ++v) {
    for (int k = 0; k < per_vertex; ++k) {
      const std::string token = scan.Token();
      float value;
      if (!absl::SimpleAtof(token, &value)) {
        return absl::StrCat("line ", scan.line(), ": vertex ", v, " of ", num_vertices,
                            ": expected a number, found ", Quoted(token));
      }
    }
    if (colors) scan.RestOfLineHasText();  // read_ascii's getline of the colour
  }
  const uint32_t max_corners = std::max<uint32_t>(3, num_vertices);
  for (uint32_t f = 0; f < num_faces; ++f) {
    const std::string token = scan.Token();
    const std::optional<uint32_t> corners = OffCount(token);
    if (!corners || *corners < 3 || *corners > max_corners) {
      return absl::StrCat("line ", scan.line(), ": face ", f, " of ", num_faces,
                          ": expected a corner count 3..", max_corners, " (the file has ",
                          num_vertices, " vertices), found ", Quoted(token));
    }
    for (uint32_t c = 0; c < *corners; ++c) {
      const std::string index = scan.Token();
      if (!OffCount(index)) {
        return absl::StrCat("line ", scan.line(), ": face ", f, " corner ", c,
                            ": expected a vertex index, found ", Quoted(index));
      }
    }
    if (scan.RestOfLineHasText()) {
      return absl::StrCat("line ", scan.line() - 1, ": face ", f, " has more than its ", *corners,
                          " corners on its line (face colours are not supported)");
    }
  }
  return std::string();
}

// Receives vertices and faces straight from an OpenMesh reader. Everything but
// positions and faces is ignored. The reader reports errors only as a bool, so
// the first problem this importer sees is kept for the error message.
class MeshImporter final : public omio::BaseImporter {
 public:
  OpenMesh::VertexHandle add_vertex(const OpenMesh::Vec3f& p) override {
    coords_.insert(coords_.end(), {p[0], p[1], p[2]});
    return OpenMesh::VertexHandle(static_cast<int>(coords_.size() / 3 - 1));
  }
  OpenMesh::VertexHandle add_vertex() override { return add_vertex(OpenMesh::Vec3f(0, 0, 0)); }
  void set_point(OpenMesh::VertexHandle vh, const OpenMesh::Vec3f& p) override {
    if (!vh.is_valid() || static_cast<size_t>(vh.idx()) >= n_vertices()) return;
    std::copy(p.data(), p.data() + 3, coords_.begin() + 3 * vh.idx());
  }

  OpenMesh::FaceHandle add_face(const VHandles& corners) override {
    const int file_face = num_file_faces_++;
    if (corners.size() < 3) {
      SetError(absl::StrCat("face ", file_face, " has ", corners.size(),
                            " corners; a face needs at least 3"));
      return OpenMesh::FaceHandle();
    }
    const int num_vertices = static_cast<int>(n_vertices());
    for (size_t c = 0; c < corners.size(); ++c) {
      const int index = corners[c].idx();
      if (index < 0 || index >= num_vertices) {
        SetError(absl::StrCat("face ", file_face, " corner ", c, " refers to vertex ", index,
                              ", but only ", num_vertices, " vertices precede it"));
        return OpenMesh::FaceHandle();
      }
    }
    const int first_triangle = static_cast<int>(indices_.size() / 3);
    for (size_t c = 1; c + 1 < corners.size(); ++c) {
      indices_.insert(indices_.end(), {corners[0].idx(), corners[c].idx(), corners[c + 1].idx()});
    }
    return OpenMesh::FaceHandle(first_triangle);
  }

  // Halfedge-level construction is only used by OpenMesh's own .om format.
  OpenMesh::HalfedgeHandle add_edge(OpenMesh::VertexHandle, OpenMesh::VertexHandle) override {
    SetError("the file needs halfedge-level construction, which is not supported");
    return OpenMesh::HalfedgeHandle();
  }
  OpenMesh::FaceHandle add_face(OpenMesh::HalfedgeHandle) override {
    SetError("the file needs halfedge-level construction, which is not supported");
    return OpenMesh::FaceHandle();
  }

  // Attributes we do not keep.
  void add_face_texcoords(OpenMesh::FaceHandle, OpenMesh::VertexHandle,
                          const std::vector<OpenMesh::Vec2f>&) override {}
  void add_face_texcoords(OpenMesh::FaceHandle, OpenMesh::VertexHandle,
                          const std::vector<OpenMesh::Vec3f>&) override {}
  void set_face_texindex(OpenMesh::FaceHandle, int) override {}
  void set_halfedge(OpenMesh::VertexHandle, OpenMesh::HalfedgeHandle) override {}
  void set_normal(OpenMesh::VertexHandle, const OpenMesh::Vec3f&) override {}
  void set_normal(OpenMesh::VertexHandle, const OpenMesh::Vec3d&) override {}
  void set_color(OpenMesh::VertexHandle, const OpenMesh::Vec3uc&) override {}
  void set_color(OpenMesh::VertexHandle, const OpenMesh::Vec4uc&) override {}
  void set_color(OpenMesh::VertexHandle, const OpenMesh::Vec3f&) override {}
  void set_color(OpenMesh::VertexHandle, const OpenMesh::Vec4f&) override {}
  void set_texcoord(OpenMesh::VertexHandle, const OpenMesh::Vec2f&) override {}
  void set_status(OpenMesh::VertexHandle, const OpenMesh::Attributes::StatusInfo&) override {}
  void set_next(OpenMesh::HalfedgeHandle, OpenMesh::HalfedgeHandle) override {}
  void set_face(OpenMesh::HalfedgeHandle, OpenMesh::FaceHandle) override {}
  void request_face_texcoords2D() override {}
  void set_texcoord(OpenMesh::HalfedgeHandle, const OpenMesh::Vec2f&) override {}
  void set_texcoord(OpenMesh::VertexHandle, const OpenMesh::Vec3f&) override {}
  void set_texcoord(OpenMesh::HalfedgeHandle, const OpenMesh::Vec3f&) override {}
  void set_status(OpenMesh::HalfedgeHandle, const OpenMesh::Attributes::StatusInfo&) override {}
  void set_color(OpenMesh::EdgeHandle, const OpenMesh::Vec3uc&) override {}
  void set_color(OpenMesh::EdgeHandle, const OpenMesh::Vec4uc&) override {}
  void set_color(OpenMesh::EdgeHandle, const OpenMesh::Vec3f&) override {}
  void set_color(OpenMesh::EdgeHandle, const OpenMesh::Vec4f&) override {}
  void set_status(OpenMesh::EdgeHandle, const OpenMesh::Attributes::StatusInfo&) override {}
  void set_normal(OpenMesh::FaceHandle, const OpenMesh::Vec3f&) override {}
  void set_normal(OpenMesh::FaceHandle, const OpenMesh::Vec3d&) override {}
  void set_color(OpenMesh::FaceHandle, const OpenMesh::Vec3uc&) override {}
  void set_color(OpenMesh::FaceHandle, const OpenMesh::Vec4uc&) override {}
  void set_color(OpenMesh::FaceHandle, const OpenMesh::Vec3f&) override {}
  void set_color(OpenMesh::FaceHandle, const OpenMesh::Vec4f&) override {}
  void set_status(OpenMesh::FaceHandle, const OpenMesh::Attributes::StatusInfo&) override {}
  void add_texture_information(int, std::string) override {}

  void reserve(unsigned int num_vertices, unsigned int, unsigned int num_faces) override {
    // Counts come from file headers; cap the reservation so that a lying
    // header cannot make us allocate gigabytes before a single face is read.
    constexpr unsigned int kMaxReserve = 1u << 22;
    coords_.reserve(3 * size_t{std::min(num_vertices, kMaxReserve)});
    indices_.reserve(3 * size_t{std::min(num_faces, kMaxReserve)});
  }

  size_t n_vertices() const override { return coords_.size() / 3; }
  size_t n_faces() const override { return indices_.size() / 3; }
  size_t n_edges() const override { return 0; }

  const std::optional<std::string>& error() const { return error_; }

  Mesh TakeMesh() {
    Mesh mesh;
    mesh.vertices = Eigen::Map<const Vertices>(coords_.data(), n_vertices(), 3);
    mesh.faces = Eigen::Map<const Faces>(indices_.data(), n_faces(), 3);
    return mesh;
  }

 private:
  void SetError(std::string message) {
    if (!error_) error_ = std::move(message);
  }

  std::vector<float> coords_;     // x0 y0 z0 x1 ...
  std::vector<int32_t> indices_;  // a0 b0 c0 a1 ...
  int num_file_faces_ = 0;
  std::optional<std::string> error_;
};

// Presents a rigless::Mesh to an OpenMesh writer: positions and triangles only.
class MeshExporter final : public omio::BaseExporter {
 public:
  explicit MeshExporter(const Mesh& mesh) : mesh_(mesh) {}

  OpenMesh::Vec3f point(OpenMesh::VertexHandle vh) const override {
    const auto row = mesh_.vertices.row(vh.idx());
    return OpenMesh::Vec3f(row(0), row(1), row(2));
  }
  OpenMesh::Vec3d pointd(OpenMesh::VertexHandle vh) const override {
    return OpenMesh::Vec3d(point(vh));
  }
  bool is_point_double() const override { return false; }

  unsigned int get_vhandles(OpenMesh::FaceHandle fh,
                            std::vector<OpenMesh::VertexHandle>& corners) const override {
    corners.clear();
    for (int c = 0; c < 3; ++c) corners.emplace_back(mesh_.faces(fh.idx(), c));
    return 3;
  }

  // The STL writer asks for face normals; give the geometric one.
  OpenMesh::Vec3f normal(OpenMesh::FaceHandle fh) const override {
    const Eigen::Vector3f a = mesh_.vertices.row(mesh_.faces(fh.idx(), 0));
    const Eigen::Vector3f b = mesh_.vertices.row(mesh_.faces(fh.idx(), 1));
    const Eigen::Vector3f c = mesh_.vertices.row(mesh_.faces(fh.idx(), 2));
    // normalized() leaves a zero vector (degenerate triangle) at zero.
    const Eigen::Vector3f n = (b - a).cross(c - a).normalized();
    return OpenMesh::Vec3f(n.x(), n.y(), n.z());
  }
  OpenMesh::Vec3d normald(OpenMesh::FaceHandle fh) const override {
    return OpenMesh::Vec3d(normal(fh));
  }

  // Attributes we do not have; writers only ask for them when has_*() says so.
  OpenMesh::Vec3f normal(OpenMesh::VertexHandle) const override { return {0, 0, 0}; }
  OpenMesh::Vec3d normald(OpenMesh::VertexHandle) const override { return {0, 0, 0}; }
  bool is_normal_double() const override { return false; }
  OpenMesh::Vec3uc color(OpenMesh::VertexHandle) const override { return {0, 0, 0}; }
  OpenMesh::Vec4uc colorA(OpenMesh::VertexHandle) const override { return {0, 0, 0, 0}; }
  OpenMesh::Vec3ui colori(OpenMesh::VertexHandle) const override { return {0, 0, 0}; }
  OpenMesh::Vec4ui colorAi(OpenMesh::VertexHandle) const override { return {0, 0, 0, 0}; }
  OpenMesh::Vec3f colorf(OpenMesh::VertexHandle) const override { return {0, 0, 0}; }
  OpenMesh::Vec4f colorAf(OpenMesh::VertexHandle) const override { return {0, 0, 0, 0}; }
  OpenMesh::Vec2f texcoord(OpenMesh::VertexHandle) const override { return {0, 0}; }
  OpenMesh::Vec2f texcoord(OpenMesh::HalfedgeHandle) const override { return {0, 0}; }
  OpenMesh::Attributes::StatusInfo status(OpenMesh::VertexHandle) const override { return {}; }
  OpenMesh::HalfedgeHandle getHeh(OpenMesh::FaceHandle, OpenMesh::VertexHandle) const override {
    return OpenMesh::HalfedgeHandle();
  }
  unsigned int get_face_texcoords(std::vector<OpenMesh::Vec2f>&) const override { return 0; }
  OpenMesh::Vec3uc color(OpenMesh::FaceHandle) const override { return {0, 0, 0}; }
  OpenMesh::Vec4uc colorA(OpenMesh::FaceHandle) const override { return {0, 0, 0, 0}; }
  OpenMesh::Vec3ui colori(OpenMesh::FaceHandle) const override { return {0, 0, 0}; }
  OpenMesh::Vec4ui colorAi(OpenMesh::FaceHandle) const override { return {0, 0, 0, 0}; }
  OpenMesh::Vec3f colorf(OpenMesh::FaceHandle) const override { return {0, 0, 0}; }
  OpenMesh::Vec4f colorAf(OpenMesh::FaceHandle) const override { return {0, 0, 0, 0}; }
  OpenMesh::Attributes::StatusInfo status(OpenMesh::FaceHandle) const override { return {}; }
  OpenMesh::Vec3uc color(OpenMesh::EdgeHandle) const override { return {0, 0, 0}; }
  OpenMesh::Vec4uc colorA(OpenMesh::EdgeHandle) const override { return {0, 0, 0, 0}; }
  OpenMesh::Vec3ui colori(OpenMesh::EdgeHandle) const override { return {0, 0, 0}; }
  OpenMesh::Vec4ui colorAi(OpenMesh::EdgeHandle) const override { return {0, 0, 0, 0}; }
  OpenMesh::Vec3f colorf(OpenMesh::EdgeHandle) const override { return {0, 0, 0}; }
  OpenMesh::Vec4f colorAf(OpenMesh::EdgeHandle) const override { return {0, 0, 0, 0}; }
  OpenMesh::Attributes::StatusInfo status(OpenMesh::EdgeHandle) const override { return {}; }
  int get_halfedge_id(OpenMesh::VertexHandle) override { return -1; }
  int get_halfedge_id(OpenMesh::FaceHandle) override { return -1; }
  int get_next_halfedge_id(OpenMesh::HalfedgeHandle) override { return -1; }
  int get_to_vertex_id(OpenMesh::HalfedgeHandle) override { return -1; }
  int get_face_id(OpenMesh::HalfedgeHandle) override { return -1; }
  OpenMesh::Attributes::StatusInfo status(OpenMesh::HalfedgeHandle) const override { return {}; }

  // The PLY writer looks for custom properties in the kernel without checking
  // for null; an empty kernel has none.
  const OpenMesh::BaseKernel* kernel() override { return &no_properties_; }

  size_t n_vertices() const override { return static_cast<size_t>(mesh_.num_vertices()); }
  size_t n_faces() const override { return static_cast<size_t>(mesh_.num_faces()); }
  size_t n_edges() const override { return 0; }
  bool is_triangle_mesh() const override { return true; }

 private:
  const Mesh& mesh_;
  OpenMesh::BaseKernel no_properties_;
};

}  // namespace

bool IsMeshFile(const std::filesystem::path& path) { return SupportedExtension(path).has_value(); }

absl::StatusOr<Mesh> ReadMesh(const std::filesystem::path& path) {
  const std::optional<std::string> ext = SupportedExtension(path);
  if (!ext) return UnknownExtension(path);
  std::error_code ec;
  const std::filesystem::file_status st = std::filesystem::status(path, ec);
  if (!std::filesystem::exists(st)) {
    return absl::NotFoundError(absl::StrCat(path.string(), ": mesh file does not exist"));
  }
  if (!std::filesystem::is_regular_file(st)) {
    return absl::InvalidArgumentError(
        absl::StrCat(path.string(), ": not a regular file, cannot read a mesh from it"));
  }

  if (*ext == "ply") {
    if (const std::string problem = PlyHeaderProblem(path); !problem.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat(path.string(), ": invalid ply mesh: ", problem));
    }
  }
  if (*ext == "obj") {
    if (const std::string problem = ObjProblem(path); !problem.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat(path.string(), ": invalid obj mesh: ", problem));
    }
  }
  if (*ext == "off") {
    if (const std::string problem = OffProblem(path); !problem.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat(path.string(), ": invalid off mesh: ", problem));
    }
  }
  MeshImporter importer;
  bool parsed = false;
  {
    absl::MutexLock lock(&OpenMeshIoMutex());
    omio::Options options = omio::Options::Default;
    parsed = omio::IOManager().read(path.string(), importer, options);
  }
  if (importer.error()) {
    return absl::InvalidArgumentError(
        absl::StrCat(path.string(), ": invalid ", *ext, " mesh: ", *importer.error()));
  }
  if (!parsed) {
    return absl::InvalidArgumentError(
        absl::StrCat(path.string(), ": OpenMesh's ", *ext, " reader could not parse the file"));
  }
  if (importer.n_vertices() == 0 || importer.n_faces() == 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(path.string(), ": mesh is empty (", importer.n_vertices(), " vertices, ",
                     importer.n_faces(), " triangles); expected at least one triangle"));
  }
  return importer.TakeMesh();
}

absl::Status WriteMesh(const std::filesystem::path& path, const Mesh& mesh) {
  const std::optional<std::string> ext = SupportedExtension(path);
  if (!ext) return UnknownExtension(path);
  const int num_vertices = mesh.num_vertices();
  for (int f = 0; f < mesh.num_faces(); ++f) {
    for (int c = 0; c < 3; ++c) {
      const int index = mesh.faces(f, c);
      if (index < 0 || index >= num_vertices) {
        return absl::InvalidArgumentError(absl::StrCat(
            path.string(), ": cannot write mesh: face ", f, " corner ", c, " refers to vertex ",
            index, ", but the mesh has ", num_vertices, " vertices"));
      }
    }
  }

  omio::Options options = omio::Options::Default;
  if (*ext == "ply" || *ext == "stl") {
    options += omio::Options::Binary;
    options += omio::Options::LSB;
  }
  // 9 significant digits identify every float exactly.
  constexpr std::streamsize kFloatDigits = 9;
  MeshExporter exporter(mesh);
  bool written = false;
  {
    absl::MutexLock lock(&OpenMeshIoMutex());
    // OpenMesh's writers announce every file on its info log ("[OBJWriter] :
    // write file"), which buries a tool's own progress output; its error log
    // (omerr) stays on until a proxy is built (core/preprocess/proxy.cc turns it off for
    // good). Restored afterwards, under the same lock.
    const bool log_was_enabled = omlog().is_enabled();
    omlog().disable();
    written = omio::IOManager().write(path.string(), exporter, options, kFloatDigits);
    if (log_was_enabled) omlog().enable();
  }
  if (!written) {
    return absl::InternalError(absl::StrCat(path.string(), ": OpenMesh's ", *ext,
                                            " writer failed (does the folder exist and is it "
                                            "writable?)"));
  }
  return absl::OkStatus();
}

}  // namespace rigless
