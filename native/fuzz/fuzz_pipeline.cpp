// libFuzzer target: runPipeline(until field) on small meshes decoded from the bytes (see fuzz_harness.h): raw
// triangle soups, and plates / tori / spheres / boxes edited by vertex moves, snaps, flips, deletions, splits,
// rescaling and option changes. Finding = anything but success or InvalidInput, or an accepted result whose index
// sum is not the Euler characteristic.
#include "fuzz_harness.h"

#include <OpenMesh/Core/System/omstream.hh>

#include <cstdlib>
#include <exception>
#include <iostream>

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  omerr().disable();
  omlog().disable();
  omout().disable();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size > 4096) return 0; // small meshes only: keeps each run in milliseconds
  try {
    tmesh::fuzz::runPipelineInput(data, size);
  } catch (const std::exception& e) {
    std::cerr << "fuzz_pipeline finding: " << e.what() << std::endl;
    std::abort();
  }
  return 0;
}
