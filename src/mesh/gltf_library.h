// tinygltf (Debian's libtinygltf-dev), as every file of src/mesh includes it. Its implementation
// is compiled into this library (gltf_library.cpp) instead of linking libtinygltf.so: libdraco.so
// exports an older tinygltf of its own under the same symbol names, and the dynamic linker binds
// our calls to whichever comes first. Images are never decoded, nor read from files.
#pragma once

#define TINYGLTF_NO_STB_IMAGE
#define TINYGLTF_NO_STB_IMAGE_WRITE
#define TINYGLTF_NO_EXTERNAL_IMAGE
#include <tiny_gltf.h>
