#include "detail/cores.h"

#include <algorithm>
#include <thread>

namespace tmesh::detail {
namespace {

std::atomic<int> gTakenCores{0}; // threads of the library besides the callers'

int hardwareThreads() { return int(std::max(1u, std::thread::hardware_concurrency())); }

} // namespace

TakenCore TakenCore::take() {
  ++gTakenCores;
  return TakenCore(true);
}

TakenCore TakenCore::takeIfFree() {
  int taken = gTakenCores.load();
  while (taken + 1 < hardwareThreads())
    if (gTakenCores.compare_exchange_weak(taken, taken + 1)) return TakenCore(true);
  return TakenCore(false);
}

bool TakenCore::anyFree() { return gTakenCores.load() + 1 < hardwareThreads(); }

TakenCore::~TakenCore() {
  if (taken_) --gTakenCores;
}

} // namespace tmesh::detail
