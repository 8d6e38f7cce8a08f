#include "core/io/bvh_body.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "core/base/status_macros.h"

namespace rigless {
namespace {

constexpr int kSides = 8;
constexpr int kRings = 3;
constexpr int kVerticesPerBone = kSides * kRings + 2;

// Appends a capped prism from a to b with radius r; returns nothing, fills `mesh` rows.
void AddPrism(const Eigen::Vector3f& a, const Eigen::Vector3f& b, float r,
              std::vector<Eigen::Vector3f>* vertices, std::vector<Eigen::Vector3i>* faces) {
  const Eigen::Vector3f axis = (b - a).normalized();
  const Eigen::Vector3f helper =
      std::abs(axis.y()) < 0.9f ? Eigen::Vector3f::UnitY() : Eigen::Vector3f::UnitX();
  const Eigen::Vector3f u = axis.cross(helper).normalized();
  const Eigen::Vector3f w = axis.cross(u);
  const int base = static_cast<int>(vertices->size());
  for (int ring = 0; ring < kRings; ++ring) {
    const Eigen::Vector3f centre = a + (b - a) * (static_cast<float>(ring) / (kRings - 1));
    for (int s = 0; s < kSides; ++s) {
      const float angle = 2.0f * static_cast<float>(M_PI) * s / kSides;
      vertices->push_back(centre + r * (std::cos(angle) * u + std::sin(angle) * w));
    }
  }
  const int cap_a = base + kSides * kRings, cap_b = cap_a + 1;
  vertices->push_back(a - 0.5f * r * axis);
  vertices->push_back(b + 0.5f * r * axis);
  auto at = [&](int ring, int s) { return base + ring * kSides + (s % kSides); };
  for (int ring = 0; ring + 1 < kRings; ++ring) {
    for (int s = 0; s < kSides; ++s) {  // outward: counter-clockwise seen from outside
      faces->emplace_back(at(ring, s), at(ring, s + 1), at(ring + 1, s + 1));
      faces->emplace_back(at(ring, s), at(ring + 1, s + 1), at(ring + 1, s));
    }
  }
  for (int s = 0; s < kSides; ++s) {
    faces->emplace_back(cap_a, at(0, s + 1), at(0, s));
    faces->emplace_back(cap_b, at(kRings - 1, s), at(kRings - 1, s + 1));
  }
}

}  // namespace

absl::StatusOr<BvhBody> BuildBvhBody(const BvhMotion& motion, const BvhBodyOptions& options) {
  if (!(options.radius_of_length > 0) || !(options.min_radius_of_height > 0) ||
      !(options.max_radius_of_height >= options.min_radius_of_height) ||
      !(options.min_length_of_height >= 0)) {
    return absl::InvalidArgumentError("BVH body: radii must be positive, min <= max");
  }
  BvhBody body;
  body.rest_world = RestPoseTransforms(motion);
  const int num_joints = static_cast<int>(motion.joints.size());
  struct Segment {
    int joint;
    Eigen::Vector3f a, b;
  };
  std::vector<Segment> segments;
  float lo = std::numeric_limits<float>::infinity(), hi = -lo;
  for (int j = 0; j < num_joints; ++j) {
    const Eigen::Vector3f origin = body.rest_world[j].translation();
    lo = std::min(lo, origin.y());
    hi = std::max(hi, origin.y());
    const int parent = motion.joints[j].parent;
    if (parent >= 0) segments.push_back({parent, body.rest_world[parent].translation(), origin});
    for (const Eigen::Vector3f& end : motion.joints[j].end_sites) {
      const Eigen::Vector3f tip = body.rest_world[j] * end;
      lo = std::min(lo, tip.y());
      hi = std::max(hi, tip.y());
      segments.push_back({j, origin, tip});
    }
  }
  const float height = hi - lo;
  std::vector<Eigen::Vector3f> vertices;
  std::vector<Eigen::Vector3i> faces;
  for (const Segment& s : segments) {
    const float length = (s.b - s.a).norm();
    if (!(length > options.min_length_of_height * height) || !(height > 0)) continue;
    const float r =
        std::clamp(options.radius_of_length * length, options.min_radius_of_height * height,
                   options.max_radius_of_height * height);
    body.bones.push_back({s.joint, s.a, s.b, static_cast<int>(vertices.size())});
    AddPrism(s.a, s.b, r, &vertices, &faces);
    body.vertex_joint.insert(body.vertex_joint.end(), kVerticesPerBone, s.joint);
  }
  if (body.bones.empty()) {
    return absl::InvalidArgumentError(absl::StrCat("BVH body: no bone is longer than ",
                                                   options.min_length_of_height,
                                                   " of the skeleton's "
                                                   "height (",
                                                   height, " file units)"));
  }
  body.rest.vertices.resize(static_cast<Eigen::Index>(vertices.size()), 3);
  for (size_t v = 0; v < vertices.size(); ++v) body.rest.vertices.row(v) = vertices[v].transpose();
  body.rest.faces.resize(static_cast<Eigen::Index>(faces.size()), 3);
  for (size_t f = 0; f < faces.size(); ++f) body.rest.faces.row(f) = faces[f].transpose();
  return body;
}

absl::StatusOr<Vertices> PoseBvhBody(const BvhMotion& motion, const BvhBody& body, int frame) {
  RIGLESS_ASSIGN_OR_RETURN(const std::vector<Eigen::Isometry3f> world,
                           ForwardKinematics(motion, frame));
  std::vector<Eigen::Isometry3f> maps(world.size());
  for (size_t j = 0; j < world.size(); ++j) maps[j] = world[j] * body.rest_world[j].inverse();
  Vertices out(body.rest.num_vertices(), 3);
  for (int v = 0; v < body.rest.num_vertices(); ++v) {
    out.row(v) = (maps[body.vertex_joint[v]] * body.rest.vertices.row(v).transpose()).transpose();
  }
  return out;
}

}  // namespace rigless
