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

// sin_cos_near: sin and cos of x rotated from a reference angle's within
// kNearAngle. Good to about an ulp of 1 absolute (as sin_cos is near the
// zeros of sin and cos) and to 2 ulps of the value above 0.5, wherever the
// reference is.
TEST(SinCos, NearRotatesFromTheReferenceToWithinAnUlpOrSoOfLibm) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> ref(-1000.0, 1000.0), delta(-kNearAngle, kNearAngle);
  double worst_abs = 0.0, worst_ulps = 0.0;
  for (int i = 0; i < 400000; ++i) {
    const double x_ref = ref(rng);
    // Every fifth: the edge of the range, or a tiny step.
    const double d = i % 5 == 0 ? (i % 10 == 0 ? kNearAngle : -1e-9) : delta(rng);
    const double x = x_ref + d;
    double s_ref, c_ref, s, c;
    sin_cos(x_ref, s_ref, c_ref);
    sin_cos_near(x, x_ref, s_ref, c_ref, s, c);
    worst_abs = std::max({worst_abs, std::abs(s - std::sin(x)), std::abs(c - std::cos(x))});
    // In ulps of the value where it is not much smaller than the
    // reference's (whose own ulp error the rotation carries over).
    if (std::abs(std::sin(x)) > 0.5) worst_ulps = std::max(worst_ulps, ulps(s, std::sin(x)));
    if (std::abs(std::cos(x)) > 0.5) worst_ulps = std::max(worst_ulps, ulps(c, std::cos(x)));
  }
  EXPECT_LE(worst_abs, 2.3e-16);
  EXPECT_LE(worst_ulps, 2.0);
}

// Up to kShortNearAngle the rotation's series stop a term earlier, in
// Estrin's form: from a reference rounded from long double, as good as the
// full series (and libm's long double) up to that bound and just past it,
// where the full series takes over.
TEST(SinCos, NearsShortSeriesIsAsGoodAsTheFullOneUpToItsBound) {
  std::mt19937_64 rng(12);
  std::uniform_real_distribution<double> ref(-1000.0, 1000.0), delta(-kShortNearAngle, kShortNearAngle);
  const double past = std::nextafter(kShortNearAngle, 1.0);
  double worst = 0.0;
  for (int i = 0; i < 400000; ++i) {
    const double x_ref = ref(rng);
    const double edges[] = {kShortNearAngle, -kShortNearAngle, past, -past};
    const double d = i % 2 == 0 ? edges[(i / 2) % 4] : delta(rng);
    const double x = x_ref + d;
    const double s_ref = static_cast<double>(sinl(x_ref)), c_ref = static_cast<double>(cosl(x_ref));
    double s, c;
    sin_cos_near(x, x_ref, s_ref, c_ref, s, c);
    const long double xl = x;
    worst = std::max({worst, static_cast<double>(std::abs(s - sinl(xl))),
                      static_cast<double>(std::abs(c - cosl(xl)))});
  }
  // The reference's rounding (≤ 2^-54) carried over, and the correction's
  // and the sum's.
  EXPECT_LE(worst, 2.3e-16);
}

TEST(SinCos, NearIsSinCosBeyondItsRangeAndForNonFiniteAngles) {
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  for (double x_ref : {0.3, -2.0, 500.0}) {
    double s_ref, c_ref;
    sin_cos(x_ref, s_ref, c_ref);
    for (double x : {x_ref + 2.0 * kNearAngle, x_ref - 1.0, nan, inf, -inf}) {
      double s, c, s_whole, c_whole;
      sin_cos_near(x, x_ref, s_ref, c_ref, s, c);
      sin_cos(x, s_whole, c_whole);
      if (std::isnan(s_whole)) {
        EXPECT_TRUE(std::isnan(s) && std::isnan(c)) << x;
      } else {
        EXPECT_EQ(s, s_whole) << x;
        EXPECT_EQ(c, c_whole) << x;
      }
    }
  }
}

}  // namespace
}  // namespace impactsim::core
