#include "core/base/version.h"
