// Helpers shared by the fuzz targets (fuzz/*_fuzzer.cc), the regression runner
// (regression_main.cc) and the seed generator (make_seeds.cc).
//
// The input layouts the targets read are defined here, once, so that the seed
// generator writes exactly what the targets parse:
//   * FuzzReader consumes a fuzz input front to back; reads past the end give
//     zeros / empty strings, so every byte string is a valid input.
//   * Framed messages: a u32 little-endian length, then that many bytes (clamped
//     to what is left), repeated; WriteFramed is the inverse.
#pragma once

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <string_view>
#include <vector>

// A broken promise of the code under test: print and abort, which libFuzzer
// reports as a crash (and keeps the input), and which fails a regression test.
#define FUZZ_CHECK(condition, ...)                                                            \
  do {                                                                                        \
    if (!(condition)) {                                                                       \
      std::fprintf(stderr, "%s:%d: FUZZ_CHECK(%s) failed: ", __FILE__, __LINE__, #condition); \
      std::fprintf(stderr, __VA_ARGS__);                                                      \
      std::fprintf(stderr, "\n");                                                             \
      std::abort();                                                                           \
    }                                                                                         \
  } while (0)

namespace rigless::fuzz {

class FuzzReader {
 public:
  FuzzReader(const uint8_t* data, size_t size) : data_(data), size_(size) {}

  size_t remaining() const { return size_ - pos_; }
  bool empty() const { return pos_ == size_; }

  uint8_t U8() {
    if (pos_ == size_) return 0;
    return data_[pos_++];
  }
  uint32_t U32() {
    uint32_t v = 0;
    for (int i = 0; i < 4; ++i) v |= static_cast<uint32_t>(U8()) << (8 * i);
    return v;
  }
  float F32() {
    const uint32_t bits = U32();
    float f;
    std::memcpy(&f, &bits, sizeof f);
    return f;
  }
  // Up to n bytes (fewer at the end of the input).
  std::string_view Bytes(size_t n) {
    if (n > remaining()) n = remaining();
    std::string_view out(reinterpret_cast<const char*>(data_ + pos_), n);
    pos_ += n;
    return out;
  }
  std::string_view Rest() { return Bytes(remaining()); }
  // One framed message (see the file comment).
  std::string_view Framed() { return Bytes(U32()); }

 private:
  const uint8_t* data_;
  size_t size_;
  size_t pos_ = 0;
};

inline void AppendU8(std::string& out, uint8_t v) { out.push_back(static_cast<char>(v)); }
inline void AppendU32(std::string& out, uint32_t v) {
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
}
inline void AppendF32(std::string& out, float f) {
  uint32_t bits;
  std::memcpy(&bits, &f, sizeof bits);
  AppendU32(out, bits);
}
inline void WriteFramed(std::string& out, std::string_view message) {
  AppendU32(out, static_cast<uint32_t>(message.size()));
  out.append(message);
}

// frame_fuzzer: the first byte of an input holds the codec options: bits = 8 + (byte & 0x3f)
// % 17; 0x40: options.linear = false (the re-encoding stream uses delta only); 0x80: a f32
// options.step follows.
inline uint8_t FrameOptionsByte(int bits, bool linear, bool step) {
  return static_cast<uint8_t>((bits - 8) | (linear ? 0 : 0x40) | (step ? 0x80 : 0));
}

// mesh_fuzzer: the first byte picks the OpenMesh format (byte % size).
inline constexpr const char* kMeshFormats[] = {"obj", "ply", "off", "stl"};
inline constexpr size_t kNumMeshFormats = sizeof(kMeshFormats) / sizeof(kMeshFormats[0]);

// character_fuzzer: the first byte picks the extension assimp is told (byte % size):
// the formats character.h documents, plus BVH (motion only, which must be rejected).
inline constexpr const char* kCharacterFormats[] = {"glb", "gltf",    "fbx", "dae", "x",  "b3d",
                                                    "iqm", "md5mesh", "smd", "xml", "bvh"};
inline constexpr size_t kNumCharacterFormats =
    sizeof(kCharacterFormats) / sizeof(kCharacterFormats[0]);

// frame_fuzzer: the decoder's limit on vertex_count (the server's default is 2,000,000; a
// smaller one keeps each input fast while covering the same code).
inline constexpr int kFrameFuzzMaxVertices = 100'000;

// proto_fuzzer: the first byte picks the request kind (byte % 3).
enum class ProtoKind : uint8_t { kStreamTransfer = 0, kUploadMesh = 1, kTransfer = 2 };

}  // namespace rigless::fuzz
