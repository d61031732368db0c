#include "detail/cores.h"

#include <algorithm>
#include <cstdlib>
#include <sched.h>
#include <thread>

namespace tmesh::detail {
namespace {

std::atomic<int> gTakenCores{0}; // threads of the library besides the callers'

/// One step of a wait: a pause for the first kSpinsBeforeYield steps (a handoff is a microsecond away), then the
/// rest of the time slice to other threads.
void pauseOrYield(int& spins) {
  constexpr int kSpinsBeforeYield = 4096;
  if (spins < kSpinsBeforeYield) {
    ++spins;
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#endif
  } else {
    std::this_thread::yield();
  }
}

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

TwoThreads::TwoThreads() : core_(TakenCore::takeIfFree()) {
  if (!core_) return;
  thread_ = std::thread([this] {
    for (int spins = 0; !stop_.load(std::memory_order_acquire);) {
      const std::function<void()>* task = task_.load(std::memory_order_acquire);
      if (!task) {
        pauseOrYield(spins);
        continue;
      }
      try {
        (*task)();
      } catch (...) {
        failure_ = std::current_exception();
      }
      task_.store(nullptr, std::memory_order_relaxed);
      done_.store(true, std::memory_order_release);
      spins = 0;
    }
  });
}

TwoThreads::~TwoThreads() {
  if (!thread_.joinable()) return;
  stop_.store(true, std::memory_order_release);
  thread_.join();
}

void TwoThreads::run(const std::function<void()>& mine, const std::function<void()>& theirs) {
  const auto call = [](const std::function<void()>& task) {
    try {
      task();
    } catch (...) {
      return std::current_exception();
    }
    return std::exception_ptr();
  };
  failure_ = nullptr;
  if (core_) {
    done_.store(false, std::memory_order_relaxed);
    task_.store(&theirs, std::memory_order_release);
  }
  const std::exception_ptr mineFailed = call(mine); // `theirs` may still use the caller's frame: it ends first
  if (core_)
    for (int spins = 0; !done_.load(std::memory_order_acquire);) pauseOrYield(spins);
  else
    failure_ = call(theirs);
  if (mineFailed) std::rethrow_exception(mineFailed);
  if (failure_) std::rethrow_exception(failure_);
}

} // namespace tmesh::detail
