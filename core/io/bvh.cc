#include "core/io/bvh.h"

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <fstream>
#include <numbers>
#include <optional>
#include <string>
#include <system_error>
#include <unordered_map>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "core/base/status_macros.h"

namespace rigless {
namespace {

constexpr std::array<std::pair<std::string_view, BvhChannel>, 6> kChannelNames = {{
    {"Xposition", BvhChannel::kXPosition},
    {"Yposition", BvhChannel::kYPosition},
    {"Zposition", BvhChannel::kZPosition},
    {"Xrotation", BvhChannel::kXRotation},
    {"Yrotation", BvhChannel::kYRotation},
    {"Zrotation", BvhChannel::kZRotation},
}};

// Debian's abseil has its own string_view type, which absl::StrCat takes and
// std::string_view does not convert to.
absl::string_view Sv(std::string_view s) { return absl::string_view(s.data(), s.size()); }

bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\f'; }

// Parses one float at the start of `token`; the whole token must be the number.
// std::from_chars rejects a leading '+', which some exporters write.
std::optional<float> ParseFloat(std::string_view token) {
  if (!token.empty() && token[0] == '+') token.remove_prefix(1);
  float value = 0;
  const auto [end, ec] = std::from_chars(token.data(), token.data() + token.size(), value);
  if (ec != std::errc() || end != token.data() + token.size() || !std::isfinite(value)) {
    return std::nullopt;
  }
  return value;
}

// Whitespace-separated tokens with 1-based line numbers, over text it does not own.
class Lexer {
 public:
  Lexer(std::string_view text, std::string_view source) : text_(text), source_(source) {}

  // Next token, or an empty view at the end of the text.
  std::string_view Next() {
    SkipSpace();
    const size_t begin = pos_;
    while (pos_ < text_.size() && !IsSpace(text_[pos_])) ++pos_;
    return text_.substr(begin, pos_ - begin);
  }

  // The rest of the current line without surrounding whitespace; moves to the
  // next line.
  std::string_view RestOfLine() {
    const size_t end = std::min(text_.find('\n', pos_), text_.size());
    std::string_view rest = text_.substr(pos_, end - pos_);
    pos_ = end;
    while (!rest.empty() && IsSpace(rest.front())) rest.remove_prefix(1);
    while (!rest.empty() && IsSpace(rest.back())) rest.remove_suffix(1);
    return rest;
  }

  absl::Status Expect(std::string_view keyword) {
    const std::string_view token = Next();
    if (token == keyword) return absl::OkStatus();
    return Error(absl::StrCat("expected ", Sv(keyword), ", found ", Describe(token)));
  }

  absl::StatusOr<float> NextFloat(std::string_view what) {
    const std::string_view token = Next();
    if (std::optional<float> value = ParseFloat(token)) return *value;
    return Error(
        absl::StrCat("expected ", Sv(what), " (a finite number), found ", Describe(token)));
  }

  absl::StatusOr<int> NextInt(std::string_view what) {
    const std::string_view token = Next();
    int value = 0;
    const auto [end, ec] = std::from_chars(token.data(), token.data() + token.size(), value);
    if (token.empty() || ec != std::errc() || end != token.data() + token.size()) {
      return Error(absl::StrCat("expected ", Sv(what), " (an integer), found ", Describe(token)));
    }
    return value;
  }

  absl::Status Error(std::string_view message) const {
    return absl::InvalidArgumentError(
        absl::StrCat(std::string(source_), ":", line_, ": ", std::string(message)));
  }

  int line() const { return line_; }
  size_t pos() const { return pos_; }
  std::string_view text() const { return text_; }
  void set_pos(size_t pos, int line) {
    pos_ = pos;
    line_ = line;
  }

  static std::string Describe(std::string_view token) {
    return token.empty() ? "the end of the file" : absl::StrCat("'", std::string(token), "'");
  }

 private:
  void SkipSpace() {
    while (pos_ < text_.size() && IsSpace(text_[pos_])) {
      if (text_[pos_] == '\n') ++line_;
      ++pos_;
    }
  }

  std::string_view text_;
  std::string_view source_;
  size_t pos_ = 0;
  int line_ = 1;
};

absl::StatusOr<Eigen::Vector3f> ParseOffset(Lexer& lexer) {
  RIGLESS_RETURN_IF_ERROR(lexer.Expect("OFFSET"));
  Eigen::Vector3f offset;
  for (int axis = 0; axis < 3; ++axis) {
    RIGLESS_ASSIGN_OR_RETURN(offset[axis], lexer.NextFloat("an OFFSET coordinate"));
  }
  return offset;
}

absl::Status ParseChannels(Lexer& lexer, BvhJoint& joint) {
  RIGLESS_ASSIGN_OR_RETURN(const int count, lexer.NextInt("the channel count"));
  if (count < 0 || count > 6) {
    return lexer.Error(
        absl::StrCat("joint '", joint.name, "' declares ", count, " channels; a joint has 0 to 6"));
  }
  for (int c = 0; c < count; ++c) {
    const std::string_view token = lexer.Next();
    const auto* it = std::find_if(kChannelNames.begin(), kChannelNames.end(),
                                  [&](const auto& entry) { return entry.first == token; });
    if (it == kChannelNames.end()) {
      return lexer.Error(absl::StrCat("unknown channel ", Lexer::Describe(token), " of joint '",
                                      joint.name, "' (expected X/Y/Z position or rotation)"));
    }
    if (std::find(joint.channels.begin(), joint.channels.end(), it->second) !=
        joint.channels.end()) {
      return lexer.Error(
          absl::StrCat("joint '", joint.name, "' lists channel ", std::string(token), " twice"));
    }
    joint.channels.push_back(it->second);
  }
  return absl::OkStatus();
}

// HIERARCHY up to and including the MOTION keyword. Iterative, so that deeply
// nested (hostile) files cannot overflow the stack.
absl::Status ParseHierarchy(Lexer& lexer, BvhMotion& motion) {
  RIGLESS_RETURN_IF_ERROR(lexer.Expect("HIERARCHY"));
  std::vector<int> open;  // joints whose '}' has not been seen yet
  std::unordered_map<std::string, int> line_of_name;
  while (true) {
    const std::string_view token = lexer.Next();
    if (token == "ROOT" || token == "JOINT") {
      if (token == "ROOT" && !open.empty()) {
        return lexer.Error("ROOT inside another joint; use JOINT for children");
      }
      if (token == "JOINT" && open.empty()) {
        return lexer.Error("JOINT outside any ROOT; the skeleton must start with ROOT");
      }
      const int line = lexer.line();
      std::string_view name = lexer.RestOfLine();
      bool brace_on_name_line = false;
      if (!name.empty() && name.back() == '{') {
        name.remove_suffix(1);
        while (!name.empty() && IsSpace(name.back())) name.remove_suffix(1);
        brace_on_name_line = true;
      }
      if (name.empty()) return lexer.Error(absl::StrCat(std::string(token), " without a name"));
      BvhJoint joint;
      joint.name = std::string(name);
      const auto [it, inserted] = line_of_name.emplace(joint.name, line);
      if (!inserted) {
        return lexer.Error(absl::StrCat("joint name '", joint.name,
                                        "' is used twice (first on line ", it->second, ")"));
      }
      joint.parent = open.empty() ? -1 : open.back();
      if (!brace_on_name_line) RIGLESS_RETURN_IF_ERROR(lexer.Expect("{"));
      RIGLESS_ASSIGN_OR_RETURN(joint.offset, ParseOffset(lexer));
      // CHANNELS is optional (a joint without it is fixed).
      const size_t pos = lexer.pos();
      const int before = lexer.line();
      if (lexer.Next() == "CHANNELS") {
        RIGLESS_RETURN_IF_ERROR(ParseChannels(lexer, joint));
      } else {
        lexer.set_pos(pos, before);
      }
      joint.first_channel = motion.num_channels;
      motion.num_channels += static_cast<int>(joint.channels.size());
      open.push_back(static_cast<int>(motion.joints.size()));
      motion.joints.push_back(std::move(joint));
    } else if (token == "End") {
      if (open.empty()) return lexer.Error("End Site outside any joint");
      RIGLESS_RETURN_IF_ERROR(lexer.Expect("Site"));
      RIGLESS_RETURN_IF_ERROR(lexer.Expect("{"));
      RIGLESS_ASSIGN_OR_RETURN(Eigen::Vector3f offset, ParseOffset(lexer));
      RIGLESS_RETURN_IF_ERROR(lexer.Expect("}"));
      motion.joints[open.back()].end_sites.push_back(offset);
    } else if (token == "}") {
      if (open.empty()) return lexer.Error("'}' without a matching '{'");
      open.pop_back();
    } else if (token == "MOTION") {
      if (!open.empty()) {
        return lexer.Error(absl::StrCat("MOTION before joint '", motion.joints[open.back()].name,
                                        "' was closed with '}'"));
      }
      if (motion.joints.empty()) return lexer.Error("HIERARCHY has no joints");
      return absl::OkStatus();
    } else {
      return lexer.Error(absl::StrCat("expected ROOT, JOINT, End Site, '}' or MOTION, found ",
                                      Lexer::Describe(token)));
    }
  }
}

// "Frames: N", "Frame Time: t" and the frame lines.
absl::Status ParseMotion(Lexer& lexer, BvhMotion& motion) {
  RIGLESS_RETURN_IF_ERROR(lexer.Expect("Frames:"));
  RIGLESS_ASSIGN_OR_RETURN(const int num_frames, lexer.NextInt("the frame count"));
  if (num_frames < 0) return lexer.Error(absl::StrCat("negative frame count ", num_frames));
  RIGLESS_RETURN_IF_ERROR(lexer.Expect("Frame"));
  RIGLESS_RETURN_IF_ERROR(lexer.Expect("Time:"));
  RIGLESS_ASSIGN_OR_RETURN(const float frame_time, lexer.NextFloat("the frame time in seconds"));
  if (!(frame_time > 0)) {
    return lexer.Error(absl::StrCat("frame time must be positive, found ", frame_time));
  }
  motion.frame_time = frame_time;
  lexer.RestOfLine();

  // Grown as lines arrive rather than sized from the header, so that a file
  // declaring more frames than it holds costs no more memory than it has bytes.
  const std::string_view text = lexer.text();
  const int64_t declared = int64_t{num_frames} * motion.num_channels;
  std::vector<float> values;
  values.reserve(static_cast<size_t>(
      std::min<int64_t>(declared, static_cast<int64_t>(text.size() - lexer.pos()) / 2 + 1)));

  size_t pos = lexer.pos();
  int line = lexer.line();
  int last_frame_line = line;
  int frame = 0;
  // Lines after the declared frames are ignored: "Frames:" is authoritative,
  // and some exporters write one extra line (e.g. assimp's Boxing_Toes.bvh).
  while (pos < text.size() && frame < num_frames) {
    ++line;  // pos is at the '\n' that ends the previous line
    const size_t end = std::min(text.find('\n', pos + 1), text.size());
    const char* p = text.data() + pos + (text[pos] == '\n' ? 1 : 0);
    const char* const line_end = text.data() + end;
    pos = end;
    int column = 0;
    while (true) {
      while (p < line_end && IsSpace(*p)) ++p;
      if (p == line_end) break;
      const char* token_end = p;
      while (token_end < line_end && !IsSpace(*token_end)) ++token_end;
      const std::string_view token(p, token_end - p);
      const std::optional<float> value = ParseFloat(token);
      if (!value) {
        lexer.set_pos(pos, line);
        return lexer.Error(absl::StrCat("frame ", frame, " value ", column, " is ",
                                        Lexer::Describe(token), ", not a finite number"));
      }
      if (column == motion.num_channels) {
        lexer.set_pos(pos, line);
        return lexer.Error(absl::StrCat("frame ", frame, " has more than the ", motion.num_channels,
                                        " values the HIERARCHY declares"));
      }
      values.push_back(*value);
      ++column;
      p = token_end;
    }
    if (column == 0) continue;  // blank line
    if (column != motion.num_channels) {
      lexer.set_pos(pos, line);
      return lexer.Error(absl::StrCat("frame ", frame, " has ", column, " values, the HIERARCHY",
                                      " declares ", motion.num_channels, " channels"));
    }
    last_frame_line = line;
    ++frame;
  }
  if (frame != num_frames) {
    lexer.set_pos(pos, last_frame_line);
    return lexer.Error(absl::StrCat("file ends after ", frame, " of the ", num_frames,
                                    " frames that Frames: declares"));
  }
  motion.frames = Eigen::Map<const BvhFrames>(values.data(), num_frames, motion.num_channels);
  return absl::OkStatus();
}

// Local transform of `joint` with its channel values at `values` (nullptr:
// all zero).
Eigen::Isometry3f LocalTransform(const BvhJoint& joint, const float* values) {
  Eigen::Vector3f translation = joint.offset;
  Eigen::Matrix3f rotation = Eigen::Matrix3f::Identity();
  if (values != nullptr) {
    constexpr float kDegToRad = std::numbers::pi_v<float> / 180.0f;
    for (size_t c = 0; c < joint.channels.size(); ++c) {
      const float v = values[joint.first_channel + c];
      switch (joint.channels[c]) {
        case BvhChannel::kXPosition:
          translation.x() += v;
          break;
        case BvhChannel::kYPosition:
          translation.y() += v;
          break;
        case BvhChannel::kZPosition:
          translation.z() += v;
          break;
        case BvhChannel::kXRotation:
          rotation = rotation * Eigen::AngleAxisf(v * kDegToRad, Eigen::Vector3f::UnitX());
          break;
        case BvhChannel::kYRotation:
          rotation = rotation * Eigen::AngleAxisf(v * kDegToRad, Eigen::Vector3f::UnitY());
          break;
        case BvhChannel::kZRotation:
          rotation = rotation * Eigen::AngleAxisf(v * kDegToRad, Eigen::Vector3f::UnitZ());
          break;
      }
    }
  }
  Eigen::Isometry3f local = Eigen::Isometry3f::Identity();
  local.linear() = rotation;
  local.translation() = translation;
  return local;
}

std::vector<Eigen::Isometry3f> WorldTransforms(const BvhMotion& motion, const float* values) {
  std::vector<Eigen::Isometry3f> world(motion.joints.size());
  for (size_t j = 0; j < motion.joints.size(); ++j) {
    const BvhJoint& joint = motion.joints[j];
    const Eigen::Isometry3f local = LocalTransform(joint, values);
    // Parents precede children (ParseBvh's order), so world[parent] is ready.
    world[j] = joint.parent < 0 ? local : world[joint.parent] * local;
  }
  return world;
}

}  // namespace

int BvhMotion::FindJoint(std::string_view name) const {
  for (size_t j = 0; j < joints.size(); ++j) {
    if (joints[j].name == name) return static_cast<int>(j);
  }
  return -1;
}

absl::StatusOr<BvhMotion> ParseBvh(std::string_view text, std::string_view source_name) {
  Lexer lexer(text, source_name);
  BvhMotion motion;
  RIGLESS_RETURN_IF_ERROR(ParseHierarchy(lexer, motion));
  RIGLESS_RETURN_IF_ERROR(ParseMotion(lexer, motion));
  return motion;
}

absl::StatusOr<BvhMotion> ReadBvh(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    return absl::NotFoundError(absl::StrCat(path.string(), ": BVH file does not exist"));
  }
  std::ifstream in(path, std::ios::binary);
  if (!in.is_open()) {
    return absl::InvalidArgumentError(absl::StrCat(path.string(), ": cannot open the BVH file"));
  }
  std::string contents(std::filesystem::file_size(path, ec), '\0');
  in.read(contents.data(), static_cast<std::streamsize>(contents.size()));
  if (ec || in.gcount() != static_cast<std::streamsize>(contents.size())) {
    return absl::InvalidArgumentError(absl::StrCat(path.string(), ": cannot read the BVH file"));
  }
  return ParseBvh(contents, path.string());
}

absl::StatusOr<std::vector<Eigen::Isometry3f>> ForwardKinematics(const BvhMotion& motion,
                                                                 int frame) {
  if (frame < 0 || frame >= motion.num_frames()) {
    return absl::OutOfRangeError(absl::StrCat("BVH frame ", frame, " requested, the motion has ",
                                              motion.num_frames(), " frames"));
  }
  return WorldTransforms(motion, motion.frames.row(frame).data());
}

std::vector<Eigen::Isometry3f> RestPoseTransforms(const BvhMotion& motion) {
  return WorldTransforms(motion, nullptr);
}

}  // namespace rigless
