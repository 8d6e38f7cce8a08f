// Content ids: the SHA-256 of a blob, as lower-case hex.
//
// An uploaded rest mesh is addressed by Sha256Hex(draco_bytes), where the bytes
// are exactly what the client sends (EncodeDraco is deterministic, so the same
// mesh and options give the same id). Ids are compared as strings, so there is
// one spelling per content: 64 lower-case hex digits, no prefix.
//
// Thread safety: both functions are pure and may run concurrently.
#pragma once

#include <string>
#include <string_view>

namespace rigless {

// The SHA-256 of `bytes` as 64 lower-case hex characters, e.g. Sha256Hex("") ==
// "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855".
// Never fails on any input; if OpenSSL itself cannot compute a digest (it
// could not allocate, or its default provider is missing — a broken
// installation, not bad input) the process aborts with a message rather than
// hand out an id that does not identify the content.
std::string Sha256Hex(std::string_view bytes);

// True when `text` has the form Sha256Hex returns: exactly 64 characters, each
// 0-9 or a-f. Upper-case hex is rejected so that ids stay canonical (one
// content, one string); callers that accept user input should say so in their
// error rather than silently lower-casing it.
bool IsSha256Hex(std::string_view text);

}  // namespace rigless
