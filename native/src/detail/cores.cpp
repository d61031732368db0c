#include "detail/cores.h"

#include <algorithm>
#include <cstdlib>
#include <sched.h>
#include <thread>

namespace tmesh::detail {
namespace {

std::atomic<int> gTakenCores{0}; // threads of the library besides the callers'

} // namespace

int libraryThreads() {
  if (const char* env = std::getenv("TMESH_THREADS")) {
    char* end = nullptr;
    const long n = std::strtol(env, &end, 10);
    if (end != env && *end == '\0' && n >= 1) return int(std::min(n, 1024L));
  }
  cpu_set_t set;
  if (sched_getaffinity(0, sizeof(set), &set) == 0 && CPU_COUNT(&set) > 0) return CPU_COUNT(&set);
  return int(std::max(1u, std::thread::hardware_concurrency()));
}

TakenCore TakenCore::take() {
  ++gTakenCores;
  return TakenCore(true);
}

TakenCore TakenCore::takeIfFree() {
  int taken = gTakenCores.load();
  const int threads = libraryThreads();
  while (taken + 1 < threads)
    if (gTakenCores.compare_exchange_weak(taken, taken + 1)) return TakenCore(true);
  return TakenCore(false);
}

bool TakenCore::anyFree() { return gTakenCores.load() + 1 < libraryThreads(); }

TakenCore::~TakenCore() {
  if (taken_) --gTakenCores;
}

} // namespace tmesh::detail
