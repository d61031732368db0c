#pragma once
// The cores the library computes on, process-wide: loose parts run on a pool of threads (one per core), and the
// attempt chain of the parametrization runs a solve it may need next beside its own while a core is free
// (parametrization/attempt_chain.cpp). Which work runs where never changes a result, only when it is ready.
#include "tmesh/errors.h"

#include <atomic>
#include <exception>
#include <functional>
#include <future>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

namespace tmesh::detail {

/// The threads the library may compute on: the environment variable TMESH_THREADS (a positive integer) if set, else
/// the CPUs this process may run on (its affinity mask: `taskset`, a container's limit), else the hardware threads.
int libraryThreads();

/// One core taken for a thread of the library for as long as it lives (the caller's own thread is not counted).
class TakenCore {
public:
  /// A core for a thread that runs in any case (a worker of the loose parts' pool).
  static TakenCore take();
  /// A core if one is free (fewer threads of the library than libraryThreads(), counting the caller's), else none.
  static TakenCore takeIfFree();
  /// Whether takeIfFree would take one now (another thread may take it first).
  static bool anyFree();
  TakenCore(TakenCore&& other) noexcept : taken_(other.taken_) { other.taken_ = false; }
  TakenCore& operator=(TakenCore&&) = delete;
  TakenCore(const TakenCore&) = delete;
  ~TakenCore();
  explicit operator bool() const { return taken_; }

private:
  explicit TakenCore(bool taken) : taken_(taken) {}
  bool taken_ = false;
};

/// A second thread for splitting short loops in two, on a core taken for as long as the helper lives if one is free.
/// run(mine, theirs) runs `theirs` on the helper thread and `mine` on the caller's, and returns when both are done
/// (without a core: both on the caller's thread); an exception of either is rethrown once both are done. Between runs
/// the helper waits spinning (the handoff of a run costs about a microsecond, for loops of a fraction of a
/// millisecond), so it is for a burst of runs, not for idle time.
class TwoThreads {
public:
  TwoThreads();
  ~TwoThreads();
  TwoThreads(const TwoThreads&) = delete;
  TwoThreads& operator=(const TwoThreads&) = delete;
  explicit operator bool() const { return bool(core_); }
  void run(const std::function<void()>& mine, const std::function<void()>& theirs);

private:
  TakenCore core_;
  std::atomic<const std::function<void()>*> task_{nullptr};
  std::atomic<bool> done_{false}, stop_{false};
  std::exception_ptr failure_; // of `theirs`, written by the helper before done_
  std::thread thread_;
};

/// The caller's progress callback for work on several threads, called by one at a time (it need not be thread-safe).
/// The main work reports through operator(); work beside it asks goOn(), which repeats the last report (so the
/// caller's progress bar does not jump between the two) and returns whether to go on.
class SerializedProgress {
public:
  explicit SerializedProgress(const ProgressCallback& progress) : progress_(progress) {}
  bool operator()(std::string_view stage, double fraction) {
    if (!progress_) return true;
    std::lock_guard<std::mutex> lock(mutex_);
    stage_ = stage, fraction_ = fraction;
    return progress_(stage, fraction);
  }
  bool goOn() {
    if (!progress_) return true;
    std::lock_guard<std::mutex> lock(mutex_);
    return stage_.empty() || progress_(stage_, fraction_);
  }

private:
  const ProgressCallback& progress_;
  std::mutex mutex_;
  std::string stage_;
  double fraction_ = 0;
};

/// A computation started on a free core, whose result may be taken later or abandoned. Abandoned (or destroyed
/// untaken), it stops at its next progress call, which then returns false, and the destructor waits for its thread;
/// its exceptions are dropped. Without a free core nothing starts, and running() is false.
template <typename Result>
class Speculation {
public:
  Speculation() = default;
  /// `compute(progress)` on a free core; its progress calls go on while `goOn()` (called from that thread: serialize
  /// it) says so and it is not abandoned.
  template <typename Compute>
  Speculation(Compute compute, std::function<bool()> goOn) {
    TakenCore core = TakenCore::takeIfFree();
    if (!core) return;
    stop_ = std::make_shared<std::atomic<bool>>(false);
    ProgressCallback checked = [stop = stop_, goOn = std::move(goOn)](std::string_view, double) {
      return !*stop && (!goOn || goOn());
    };
    future_ = std::async(std::launch::async, [compute = std::move(compute), checked, held = std::move(core)]() mutable {
      return compute(checked);
    });
  }
  Speculation(Speculation&&) = default;
  Speculation& operator=(Speculation&& other) {
    abandon();
    stop_ = std::move(other.stop_);
    future_ = std::move(other.future_);
    return *this;
  }
  ~Speculation() { abandon(); }
  bool running() const { return future_.valid(); }
  /// The result (rethrows the computation's exception); only when running().
  Result take() { return future_.get(); }
  void abandon() {
    if (!future_.valid()) return;
    *stop_ = true;
    future_.wait();
    future_ = {};
  }

private:
  std::shared_ptr<std::atomic<bool>> stop_;
  std::future<Result> future_;
};

} // namespace tmesh::detail
