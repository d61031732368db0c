// libFuzzer target: the mesh file readers (OBJ / OFF / PLY / STL) followed by polygon conversion and validation.
// Input: byte 0 picks the extension and flags (see fuzz_harness.h), the rest is the file's content.
// Finding = anything but success or InvalidInput (crash, sanitizer report, other exception, broken invariant).
#include "fuzz_harness.h"

#include <OpenMesh/Core/System/omstream.hh>

#include <cstdlib>
#include <exception>
#include <iostream>

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  // OpenMesh's readers print every parse error; keep the fuzzer's output readable.
  omerr().disable();
  omlog().disable();
  omout().disable();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    tmesh::fuzz::runReaderInput(data, size);
  } catch (const std::exception& e) {
    std::cerr << "fuzz_readers finding: " << e.what() << std::endl;
    std::abort();
  }
  return 0;
}
