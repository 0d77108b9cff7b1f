// The one translation unit holding tinygltf's implementation (gltf_library.h says why).
#define TINYGLTF_IMPLEMENTATION
#include "gltf_library.h"
