#pragma once
// A developer's trace of the fallback chains (the parametrization's attempts, finer grids, remeshed copies, the
// last resort without features): one line per step on stderr while the environment variable TMESH_TRACE is set
// (docs/parametrization.md#tracing-the-fallbacks). Off, it costs one cached getenv.
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <string>

namespace tmesh::detail {

inline bool tracing() {
  static const bool on = [] {
    const char* v = std::getenv("TMESH_TRACE");
    return v != nullptr && *v != '\0' && std::string(v) != "0";
  }();
  return on;
}

/// Seconds since the first trace call of the process (the lines of one run share a clock).
inline double traceClock() {
  static const auto t0 = std::chrono::steady_clock::now();
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

inline void traceLine(const std::string& line) {
  std::fprintf(stderr, "[tmesh trace %8.2f s] %s\n", traceClock(), line.c_str());
  std::fflush(stderr);
}

} // namespace tmesh::detail

/// TMESH_TRACE(a << b << ...): one trace line, built only while tracing.
#define TMESH_TRACE(message)                                                                                          \
  do {                                                                                                                 \
    if (::tmesh::detail::tracing()) {                                                                                  \
      std::ostringstream tmesh_trace_stream;                                                                           \
      tmesh_trace_stream << message;                                                                                   \
      ::tmesh::detail::traceLine(tmesh_trace_stream.str());                                                            \
    }                                                                                                                  \
  } while (false)
