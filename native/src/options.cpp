// Ranges of the numeric options (options.h) and the validate() beside every options struct.

#include "tmesh/options.h"
#include "tmesh/pipeline.h"

#include <charconv>
#include <cmath>
#include <sstream>

namespace tmesh {

namespace {

/// A number as the messages print it: integers without a decimal point or exponent, others in the shortest form
/// that reads back as the same double (so a value just outside a bound does not print as the bound).
std::string number(double v) {
  if (std::isfinite(v) && v == std::floor(v) && std::abs(v) < 1e15) return std::to_string((long long)v);
  char buf[32];
  const auto end = std::to_chars(buf, buf + sizeof buf, v).ptr;
  return std::string(buf, end);
}

/// The interval [min, max] (ends open as flagged) in words, without the special 0.
std::string describeInterval(const OptionRange& r) {
  const bool low = std::isfinite(r.min), high = std::isfinite(r.max);
  if (low && high)
    return "in " + std::string(r.minOpen ? "(" : "[") + number(r.min) + ", " + number(r.max) + (r.maxOpen ? ")" : "]");
  if (low) return (r.minOpen ? "> " : ">= ") + number(r.min);
  if (high) return (r.maxOpen ? "< " : "<= ") + number(r.max);
  return "a finite number";
}

bool inInterval(const OptionRange& r, double v) {
  return (r.minOpen ? v > r.min : v >= r.min) && (r.maxOpen ? v < r.max : v <= r.max);
}

} // namespace

bool OptionRange::contains(double value) const {
  if (!std::isfinite(value)) return false;
  return (zero && value == 0) || inInterval(*this, value);
}

std::string OptionRange::describe() const {
  const std::string interval = describeInterval(*this);
  if (!zero) return interval;
  if (inInterval(*this, 0)) return interval + " (0: " + zero + ")";
  return "0 (" + std::string(zero) + ") or " + interval;
}

namespace detail {
void throwOptionOutOfRange(const char* stage, const char* name, const OptionRange& range, double value) {
  std::ostringstream os;
  os << stage << ": option " << name << " must be " << range.describe() << ", got " << number(value);
  throw InvalidInput(os.str());
}
} // namespace detail

void validate(const MeshOptions& options) { validateFields(options, kMeshOptionFields, "mesh"); }
void validate(const FeatureOptions& options) { validateFields(options, kFeatureOptionFields, "features"); }
void validate(const CrossFieldOptions& options) { validateFields(options, kCrossFieldOptionFields, "cross field"); }
void validate(const ParametrizationOptions& options) {
  validateFields(options, kParametrizationOptionFields, "parametrization");
}
void validate(const AlignmentOptions& options) { validateFields(options, kAlignmentOptionFields, "alignment"); }
void validate(const TMeshOptions& options) { validateFields(options, kTMeshOptionFields, "T-mesh"); }
void validate(const OptimizationOptions& options) {
  validateFields(options, kOptimizationOptionFields, "T-mesh optimization");
}
void validate(const FitOptions& options) { validateFields(options, kFitOptionFields, "surface fit"); }

void validate(const PipelineOptions& options) {
  validate(options.mesh);
  validate(options.features);
  validate(options.field);
  validate(options.param);
  validate(options.align);
  validate(options.tmesh);
  validate(options.optimize);
  validate(options.fit);
}

} // namespace tmesh
