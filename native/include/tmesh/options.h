#pragma once
/// Ranges of the numeric options: the one place that states them, read by every front end.
///
/// Each stage header has, right below its options struct, a table `k<Struct>Fields` with one OptionField per numeric
/// member: its name and its valid range. The member initialisers of the struct are the defaults (one literal each);
/// the table is the range (one literal per bound). `validate(options)` beside the struct checks every member against
/// the table and throws InvalidInput naming the option and the value received; the stages call it instead of checking
/// bounds of their own. The bindings export the tables (`_native.option_ranges()`, and `validate()` on every options
/// object), the CLI builds its range checks and help texts from them, and the add-on's `options_map.py` and its
/// Blender properties read the exported ranges and defaults.

#include "tmesh/errors.h"

#include <cstddef>
#include <limits>
#include <stdexcept>
#include <string>
#include <type_traits>

namespace tmesh {

/// The valid values of a numeric option: the finite numbers in [min, max], either end open, and 0 too when `zero`
/// names what a 0 means ("off", "never", ...), whether or not 0 lies in [min, max].
struct OptionRange {
  static constexpr double kInf = std::numeric_limits<double>::infinity();
  double min = -kInf;
  double max = kInf;
  bool minOpen = false;
  bool maxOpen = false;
  const char* zero = nullptr; ///< what 0 means when it is a special value (0 is then valid); nullptr: nothing special

  /// [lo, inf)
  static constexpr OptionRange atLeast(double lo) { return {lo, kInf, false, false, nullptr}; }
  /// (lo, inf)
  static constexpr OptionRange above(double lo) { return {lo, kInf, true, false, nullptr}; }
  /// [lo, hi]
  static constexpr OptionRange closed(double lo, double hi) { return {lo, hi, false, false, nullptr}; }
  /// (lo, hi)
  static constexpr OptionRange open(double lo, double hi) { return {lo, hi, true, true, nullptr}; }
  /// [lo, hi)
  static constexpr OptionRange closedOpen(double lo, double hi) { return {lo, hi, false, true, nullptr}; }
  /// Every finite number.
  static constexpr OptionRange any() { return {}; }
  /// This range, with 0 a special value meaning `meaning` ("off", "never", "automatic", ...).
  constexpr OptionRange withZero(const char* meaning) const {
    OptionRange r = *this;
    r.zero = meaning;
    return r;
  }

  /// Whether `value` is valid: finite, and 0 (if special) or inside [min, max].
  bool contains(double value) const;
  /// The valid values in words, as messages and help texts print them: "in (0, 180)", ">= 1", "> 0",
  /// "0 (off) or >= 1", ">= 0 (0: automatic)".
  std::string describe() const;
};

/// One numeric member of an options struct with its range: an int or a double member.
template <class Options>
struct OptionField {
  const char* name;                ///< the member's name, as messages print it (the bindings use its snake_case)
  double Options::*real = nullptr; ///< the member, if a double
  int Options::*integer = nullptr; ///< the member, if an int
  OptionRange range;

  constexpr OptionField(const char* name_, double Options::*member, OptionRange range_)
      : name(name_), real(member), range(range_) {}
  constexpr OptionField(const char* name_, int Options::*member, OptionRange range_)
      : name(name_), integer(member), range(range_) {}

  bool isInteger() const { return integer != nullptr; }
  double get(const Options& options) const { return real ? options.*real : double(options.*integer); }
  /// The default: the member's initialiser.
  double defaultValue() const { return get(Options{}); }
};

namespace detail {
/// InvalidInput "<stage>: option <name> must be <range>, got <value>".
[[noreturn]] void throwOptionOutOfRange(const char* stage, const char* name, const OptionRange& range, double value);
} // namespace detail

/// Throws InvalidInput naming the first field of `fields` whose value in `options` is outside its range.
template <class Options, std::size_t N>
void validateFields(const Options& options, const OptionField<Options> (&fields)[N], const char* stage) {
  for (const OptionField<Options>& f : fields) {
    const double value = f.get(options);
    if (!f.range.contains(value)) detail::throwOptionOutOfRange(stage, f.name, f.range, value);
  }
}

/// The row of `fields` for `member` (std::logic_error if the table has none: a missing row is a programming error).
template <class Options, std::size_t N, class T>
const OptionField<Options>& optionField(const OptionField<Options> (&fields)[N], T Options::*member) {
  static_assert(std::is_same_v<T, double> || std::is_same_v<T, int>, "numeric options are int or double");
  for (const OptionField<Options>& f : fields) {
    if constexpr (std::is_same_v<T, double>) {
      if (f.real == member) return f;
    } else {
      if (f.integer == member) return f;
    }
  }
  throw std::logic_error("option has no row in its range table");
}

} // namespace tmesh
