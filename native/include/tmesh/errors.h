#pragma once
/// Error handling for the whole library.
///
/// Three exception types, each mapped to its own Python exception by the bindings:
///  - InvalidInput:     the caller's data or options are wrong (bad mesh, bad option value).
///  - AlgorithmFailure: the input was accepted but a stage could not finish (solver failure, no convergence).
///  - Cancelled:        the progress callback asked to stop.
/// Invariants are checked with TMESH_CHECK / TMESH_REQUIRE, which throw in every build type (never `assert`).

#include <functional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>

namespace tmesh {

/// The input mesh or the options are invalid; the message names the problem and the first offending element.
class InvalidInput : public std::invalid_argument {
public:
  using std::invalid_argument::invalid_argument;
};

/// A stage failed on valid input (e.g. a sparse factorization failed); the message says which stage and why.
class AlgorithmFailure : public std::runtime_error {
public:
  using std::runtime_error::runtime_error;
};

/// The job was cancelled through the progress callback.
class Cancelled : public std::runtime_error {
public:
  Cancelled() : std::runtime_error("cancelled by the progress callback") {}
};

/// Progress callback: `stage` names the running stage, `fraction` in [0, 1] is its progress.
/// Return false to cancel; the library then throws Cancelled at the next check point.
using ProgressCallback = std::function<bool(std::string_view stage, double fraction)>;

namespace detail {
[[noreturn]] void throwCheckFailure(const char* expr, const char* file, int line, const std::string& message);
[[noreturn]] void throwInvalid(const std::string& message);
} // namespace detail

/// Reports progress and throws Cancelled if the callback asks to stop. Safe to call with an empty callback.
inline void reportProgress(const ProgressCallback& cb, std::string_view stage, double fraction) {
  if (cb && !cb(stage, fraction)) throw Cancelled();
}

} // namespace tmesh

/// Internal invariant: throws AlgorithmFailure with file and line in every build type.
#define TMESH_CHECK(cond, msg)                                                                                     \
  do {                                                                                                             \
    if (!(cond)) {                                                                                                 \
      std::ostringstream tmesh_check_os_;                                                                          \
      tmesh_check_os_ << msg;                                                                                      \
      ::tmesh::detail::throwCheckFailure(#cond, __FILE__, __LINE__, tmesh_check_os_.str());                       \
    }                                                                                                              \
  } while (0)

/// Input precondition: throws InvalidInput with the given message.
#define TMESH_REQUIRE(cond, msg)                                                                                   \
  do {                                                                                                             \
    if (!(cond)) {                                                                                                 \
      std::ostringstream tmesh_req_os_;                                                                            \
      tmesh_req_os_ << msg;                                                                                        \
      ::tmesh::detail::throwInvalid(tmesh_req_os_.str());                                                          \
    }                                                                                                              \
  } while (0)
