// The rigless version (from the CMake project version) as a string for logs and metadata.
#pragma once

#include "core/base/version_generated.h"  // IWYU pragma: export
