// The null-space ("homogeneous") accelerations the controller may add to the
// minimum-norm one (eq. 37): the paper's two, θ̈h1 (eq. 30) and θ̈h2 (eq. 36),
// and the ones beyond it, as one list. Everything that reports terms (the
// result, its proto, the DDS topics, CSV, plots, `watch`, `eval`) loops over
// this list; nothing outside core/ names a term. docs/architecture.md lists
// the files a new term touches.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "impactsim/core/arm.hpp"

namespace impactsim::core {

// In list order; the order is also the bit order of a TermSet and the order in
// which the added terms are summed into the command.
enum class Term : std::uint8_t {
  torque,   // θ̈h1 = −(I − J⁺J)M⁻¹N, eq. 30: locally minimizes joint torque
  impact,   // θ̈h2 = κ(I − J⁺J)M⁻¹∇H, eq. 36: climbs ∇H, smaller impulse
  damping,  // θ̈h3 = −Kd·θ̇h (not in the paper): bounds null-space speed
  floor,    // θ̈h4 = kf(I − J⁺J)(θ_floor − θ) (not in the paper): toward the impulse floor's pose
};
inline constexpr int kTermCount = 4;

// How one term enters the command.
enum class TermMode : std::uint8_t {
  off,       // never added
  switched,  // added iff θ̇h·θ̈h ≤ 0 (eqs. 38-40: "≤ 0" means added)
  always,    // always added (eq. 37 without switching)
};

// eqs. 38-40: whether a term in `mode` with switching product θ̇h·θ̈h is added.
constexpr bool switched_on(TermMode mode, double switch_product) {
  return mode == TermMode::always || (mode == TermMode::switched && switch_product <= 0.0);
}

// A fixed-size array indexed by Term.
template <typename T>
struct PerTerm {
  std::array<T, kTermCount> values{};
  T& operator[](Term t) { return values[static_cast<std::size_t>(t)]; }
  const T& operator[](Term t) const { return values[static_cast<std::size_t>(t)]; }
  bool operator==(const PerTerm& o) const { return values == o.values; }
  bool operator!=(const PerTerm& o) const { return values != o.values; }
};

// "Terms added" in one control period: bit i is term i of the list.
using TermSet = std::uint32_t;
inline constexpr std::size_t kTermSetCount = std::size_t{1} << kTermCount;
constexpr TermSet term_bit(Term t) { return TermSet{1} << static_cast<unsigned>(t); }
constexpr bool contains(TermSet set, Term t) { return (set & term_bit(t)) != 0; }

struct TermInfo {
  Term term;
  // Scenario field <name>_term, CSV column <name>_added, proto Term value
  // TERM_<NAME> (= index + 1), plot lane and `watch` label.
  std::string_view name;
  std::string_view symbol;    // θ̈h1, θ̈h2, ...
  std::string_view equation;  // what it is, with the paper's equation number
  TermMode default_mode;      // when no preset decides (ControllerConfig's default)
};

// Every term, in list order (kTerms[i].term == Term(i)).
inline constexpr std::array<TermInfo, kTermCount> kTerms = {{
    {Term::torque, "torque", "θ̈h1", "eq. 30: −(I − J⁺J)M⁻¹N", TermMode::switched},
    {Term::impact, "impact", "θ̈h2", "eq. 36: κ(I − J⁺J)M⁻¹∇H", TermMode::switched},
    {Term::damping, "damping", "θ̈h3", "−Kd·θ̇h (not in the paper)", TermMode::always},
    {Term::floor, "floor", "θ̈h4", "kf(I − J⁺J)(θ_floor − θ) (not in the paper)", TermMode::off},
}};

constexpr const TermInfo& info(Term term) { return kTerms[static_cast<std::size_t>(term)]; }
constexpr PerTerm<TermMode> default_term_modes() {
  PerTerm<TermMode> modes;
  for (const TermInfo& t : kTerms) modes[t.term] = t.default_mode;
  return modes;
}
std::string_view to_string(Term term);
std::optional<Term> parse_term(std::string_view name);
std::string_view to_string(TermMode mode);
std::optional<TermMode> parse_term_mode(std::string_view name);
// "torque+impact", or "none" for the empty set.
std::string describe(TermSet set);

}  // namespace impactsim::core
