#include "impactsim/core/null_space_terms.hpp"

#include <gtest/gtest.h>

#include <set>
#include <string>

namespace impactsim::core {
namespace {

TEST(NullSpaceTerms, TheListIsInEnumOrderWithUniqueNames) {
  std::set<std::string_view> names;
  for (int i = 0; i < kTermCount; ++i) {
    EXPECT_EQ(static_cast<int>(kTerms[static_cast<std::size_t>(i)].term), i);
    names.insert(kTerms[static_cast<std::size_t>(i)].name);
    EXPECT_EQ(parse_term(kTerms[static_cast<std::size_t>(i)].name), kTerms[static_cast<std::size_t>(i)].term);
  }
  EXPECT_EQ(names.size(), static_cast<std::size_t>(kTermCount));
  EXPECT_FALSE(parse_term("Torque"));
  EXPECT_EQ(to_string(Term::damping), "damping");
}

TEST(NullSpaceTerms, SetsAreBitMasksInListOrder) {
  EXPECT_EQ(term_bit(Term::torque), 1u);
  EXPECT_EQ(term_bit(Term::impact), 2u);
  EXPECT_EQ(term_bit(Term::damping), 4u);
  EXPECT_EQ(term_bit(Term::floor), 8u);
  const TermSet s = term_bit(Term::torque) | term_bit(Term::damping);
  EXPECT_TRUE(contains(s, Term::torque));
  EXPECT_FALSE(contains(s, Term::impact));
  EXPECT_EQ(describe(s), "torque+damping");
  EXPECT_EQ(describe(0), "none");
  EXPECT_EQ(kTermSetCount, 16u);
}

TEST(NullSpaceTerms, SwitchingRuleOfEqs38To40) {
  // "≤ 0" means the term is added.
  EXPECT_TRUE(switched_on(TermMode::switched, -1.0));
  EXPECT_TRUE(switched_on(TermMode::switched, 0.0));
  EXPECT_FALSE(switched_on(TermMode::switched, 1e-300));
  EXPECT_TRUE(switched_on(TermMode::always, 5.0));
  EXPECT_FALSE(switched_on(TermMode::off, -5.0));
  for (TermMode m : {TermMode::off, TermMode::switched, TermMode::always})
    EXPECT_EQ(parse_term_mode(to_string(m)), m);
  EXPECT_FALSE(parse_term_mode("sometimes"));
}

TEST(NullSpaceTerms, DefaultModesComeFromTheList) {
  const PerTerm<TermMode> modes = default_term_modes();
  for (const TermInfo& t : kTerms) EXPECT_EQ(modes[t.term], t.default_mode);
}

}  // namespace
}  // namespace impactsim::core
