#include "impactsim/core/root_finding.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace impactsim::core {
namespace {

TEST(RootFinding, LocatesCrossingsOfSmoothFunctionsWithinTolerance) {
  struct Case {
    double root;
    double (*f)(double, double);
  };
  const Case cases[] = {
      {3.1e-4, [](double x, double r) { return r - x; }},
      {7.7e-4, [](double x, double r) { return (r - x) * (1 + 50 * x); }},
      {5.0e-4, [](double x, double r) { return std::cbrt(r - x); }},  // infinite slope
      {9.99e-4, [](double x, double r) { return (r - x) * 1e-9; }},   // very flat
      {2.0e-6, [](double x, double r) { return std::exp(-(x - r) * 1e4) - 1.0; }},
  };
  for (const Case& c : cases) {
    int evaluations = 0;
    auto f = [&](double x) {
      ++evaluations;
      return c.f(x, c.root);
    };
    const double x = locate_crossing(f, 0.0, f(0.0), 1e-3, f(1e-3), 1e-12);
    EXPECT_NEAR(x, c.root, 1e-9) << "root " << c.root;
    EXPECT_LT(evaluations, 150);
  }
}

TEST(RootFinding, ReturnsEndpointsWhenNotBracketed) {
  auto f = [](double x) { return x; };
  EXPECT_EQ(locate_crossing(f, 0.0, 0.0, 1.0, -1.0, 1e-12), 0.0);
  EXPECT_EQ(locate_crossing(f, 0.0, 1.0, 1.0, 0.0, 1e-12), 1.0);
}

}  // namespace
}  // namespace impactsim::core
