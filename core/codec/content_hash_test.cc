#include "core/codec/content_hash.h"

#include <gtest/gtest.h>

#include <string>

namespace rigless {
namespace {

// FIPS 180-2 / NIST test vectors.
TEST(Sha256HexTest, KnownVectors) {
  EXPECT_EQ(Sha256Hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(Sha256Hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(Sha256Hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
}

TEST(Sha256HexTest, MillionAs) {
  EXPECT_EQ(Sha256Hex(std::string(1000000, 'a')),
            "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
}

// Content ids are of binary Draco bytes: embedded NULs must be hashed, not end the input.
TEST(Sha256HexTest, HashesEmbeddedNulBytes) {
  const std::string with_nul("a\0b", 3);
  EXPECT_NE(Sha256Hex(with_nul), Sha256Hex("a"));
  EXPECT_EQ(Sha256Hex(with_nul), Sha256Hex(std::string("a\0b", 3)));
}

TEST(IsSha256HexTest, AcceptsOwnOutput) {
  EXPECT_TRUE(IsSha256Hex(Sha256Hex("")));
  EXPECT_TRUE(IsSha256Hex(Sha256Hex("abc")));
  EXPECT_TRUE(IsSha256Hex(std::string(64, '0')));
}

TEST(IsSha256HexTest, RejectsOtherStrings) {
  const std::string good = Sha256Hex("abc");
  EXPECT_FALSE(IsSha256Hex(""));
  EXPECT_FALSE(IsSha256Hex(good.substr(0, 63)));
  EXPECT_FALSE(IsSha256Hex(good + "0"));
  std::string upper = good;
  upper[0] = 'B';
  EXPECT_FALSE(IsSha256Hex(upper));
  std::string non_hex = good;
  non_hex[10] = 'g';
  EXPECT_FALSE(IsSha256Hex(non_hex));
  std::string with_nul = good;
  with_nul[63] = '\0';
  EXPECT_FALSE(IsSha256Hex(with_nul));
  EXPECT_FALSE(IsSha256Hex("sha256:" + good.substr(7)));
}

}  // namespace
}  // namespace rigless
