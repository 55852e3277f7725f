#include "impactsim/core/sincos.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

namespace impactsim::core {
namespace {

// |a − b| in units of the last place of b (and of the smallest normal
// near zero).
double ulps(double a, double b) {
  const double ulp = std::max(std::abs(std::nextafter(b, b >= 0 ? 2.0 : -2.0) - b),
                              std::numeric_limits<double>::min());
  return std::abs(a - b) / ulp;
}

TEST(SinCos, WithinTwoUlpsOfLibmWhereverAnArmsAnglesGo) {
  std::mt19937_64 rng(5);
  for (double range : {1.0, 10.0, 1000.0, 99999.0}) {
    std::uniform_real_distribution<double> u(-range, range);
    double worst = 0.0;
    for (int i = 0; i < 200000; ++i) {
      const double x = u(rng);
      double s, c;
      sin_cos(x, s, c);
      worst = std::max({worst, ulps(s, std::sin(x)), ulps(c, std::cos(x))});
    }
    EXPECT_LE(worst, range <= 1000.0 ? 1.0 : 2.0) << "|x| < " << range;
  }
}

TEST(SinCos, NearMultiplesOfHalfPiAndAtTheQuadrantsEdges) {
  for (int k = -2000; k <= 2000; ++k) {
    const double base = k * 1.57079632679489661923;
    for (double d : {0.0, 1e-12, -1e-12, 1e-6, 0.785398163397448, -0.785398163397448}) {
      const double x = base + d;
      double s, c;
      sin_cos(x, s, c);
      // Absolute: the reduction is good to ~1e-21·k, far below an ulp of 1.
      EXPECT_LE(std::abs(s - std::sin(x)), 2.3e-16) << x;
      EXPECT_LE(std::abs(c - std::cos(x)), 2.3e-16) << x;
    }
  }
  double s, c;
  sin_cos(0.0, s, c);
  EXPECT_EQ(s, 0.0);
  EXPECT_EQ(c, 1.0);
}

TEST(SinCos, HugeAndNonFiniteAnglesAreLibms) {
  for (double x : {1e5, -3e7, 1e300}) {
    double s, c;
    sin_cos(x, s, c);
    EXPECT_EQ(s, std::sin(x)) << x;
    EXPECT_EQ(c, std::cos(x)) << x;
  }
  for (double x : {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
                   -std::numeric_limits<double>::infinity()}) {
    double s, c;
    sin_cos(x, s, c);
    EXPECT_TRUE(std::isnan(s) && std::isnan(c)) << x;
  }
}

}  // namespace
}  // namespace impactsim::core
