// sin and cos of one angle together, for the arm's kinematics: the angles
// of a planar chain are moderate (|x| < 1e5 rad), where a Cody–Waite
// reduction by π/2 and fdlibm's minimax kernels on [−π/4, π/4] (Sun
// Microsystems' fdlibm 5.3, __kernel_sin / __kernel_cos) are within an ulp
// or so of the correctly rounded values, in a fraction of libm's
// instructions (its sincos costs ~160 instructions a call here, a sixth of
// a control period's dynamics). Larger or non-finite angles go to libm.
#pragma once

#include <cmath>

namespace impactsim::core {

inline void sin_cos(double x, double& s, double& c) {
  if (!(std::abs(x) < 1.0e5)) {  // also NaN and ±inf
    s = std::sin(x);
    c = std::cos(x);
    return;
  }
  // x = k·π/2 + y, |y| ≤ π/4 (to round-off). π/2 as two parts of 33 bits,
  // so that k·part is exact for |k| < 2^20, and a 53-bit tail: y is good to
  // ~k·1e-37 absolute (no further step for heavy cancellation, as fdlibm's
  // for x within ~1e-10 of a multiple of π/2: there the error in ulps of a
  // tiny sine can exceed 2, while the absolute error stays ~1e-32).
  constexpr double kTwoOverPi = 6.36619772367581382433e-01;
  constexpr double kPio2_1 = 1.57079632673412561417e+00;   // 0x3FF921FB54400000
  constexpr double kPio2_2 = 6.07710050630396597660e-11;   // 0x3DD0B4611A600000
  constexpr double kPio2_2t = 2.02226624879595063154e-21;  // π/2 − (kPio2_1 + kPio2_2)
  // k = x·2/π rounded to the nearest integer (ties to even) by the 1.5·2^52
  // shift, three instructions where floor() takes ~18 without SSE4.1; exact
  // for |x·2/π| < 2^51, far beyond 1e5.
  constexpr double kShift = 6755399441055744.0;  // 1.5 · 2^52
  const double k = (x * kTwoOverPi + kShift) - kShift;
  const double y = ((x - k * kPio2_1) - k * kPio2_2) - k * kPio2_2t;
  const double z = y * y;
  // __kernel_sin(y, 0, 0): y + y³·P(z), and __kernel_cos(y, 0): 1 − z/2 +
  // z²·Q(z), the 1 − z/2 split as fdlibm does. P and Q have the same
  // degree: Horner's steps on the pair (P, Q) at once, in one SSE2 register
  // (lane by lane the same operations as two scalar loops: the same bits).
  typedef double Pair __attribute__((vector_size(16)));
  const Pair zz = {z, z};
  Pair pq = {1.58969099521155010221e-10, -1.13596475577881948265e-11};      // S6, C6
  pq = Pair{-2.50507602534068634195e-08, 2.08757232129817482790e-09} + zz * pq;  // S5, C5
  pq = Pair{2.75573137070700676789e-06, -2.75573143513906633035e-07} + zz * pq;  // S4, C4
  pq = Pair{-1.98412698298579493134e-04, 2.48015872894767294178e-05} + zz * pq;  // S3, C3
  pq = Pair{8.33333333332248946124e-03, -1.38888888888741095749e-03} + zz * pq;  // S2, C2
  pq = Pair{-1.66666666666666324348e-01, 4.16666666666666019037e-02} + zz * pq;  // S1, C1
  const double sin_y = y + y * z * pq[0];
  const double r = z * pq[1];
  const double hz = 0.5 * z, w = 1.0 - hz;
  const double cos_y = w + (((1.0 - w) - hz) + z * r);
  switch (static_cast<long>(k) & 3) {
    case 0: s = sin_y; c = cos_y; break;
    case 1: s = cos_y; c = -sin_y; break;
    case 2: s = -sin_y; c = -cos_y; break;
    default: s = -cos_y; c = sin_y; break;
  }
}

// The largest |x − x_ref| sin_cos_near rotates through: there the series
// below are truncated under 3e-19 (their next terms, d¹¹/11! and d¹⁰/10!).
inline constexpr double kNearAngle = 1.0 / 16.0;
// Up to this |x − x_ref| (an RK4 stage's angles from the period start's, at
// up to 15 rad/s with dt = 1 ms) the series stop a term earlier: their next
// terms, d⁹/9! and d⁸/8!, are then under 1e-19.
inline constexpr double kShortNearAngle = 1.0 / 64.0;

// sin x and cos x from s_ref = sin x_ref and c_ref = cos x_ref of a nearby
// angle, by rotating through d = x − x_ref: sin x = s_ref + (s_ref (cos d − 1)
// + c_ref sin d) and cos x = c_ref + (c_ref (cos d − 1) − s_ref sin d), with
// sin d and cos d − 1 by their Taylor series (to d⁹ and d⁸, or within
// kShortNearAngle to d⁷ and d⁶; on the pair in one SSE2 register, as
// sin_cos: the same bits as two scalar evaluations). A small correction added
// to the reference: within about an ulp of 1 absolute (the reference's own
// error carried over, sincos_test), in
// about three quarters of sin_cos's instructions and a shorter chain of
// dependent ones (no reduction, no quadrant). Farther than kNearAngle (or
// non-finite): sin_cos(x).
inline void sin_cos_near(double x, double x_ref, double s_ref, double c_ref, double& s, double& c) {
  const double d = x - x_ref;
  if (!(std::abs(d) <= kNearAngle)) {
    sin_cos(x, s, c);
    return;
  }
  const double z = d * d;
  typedef double Pair __attribute__((vector_size(16)));
  const Pair zz = {z, z};
  Pair pq;
  if (std::abs(d) <= kShortNearAngle) {
    // sin d = d + d z (−1/3! + z (1/5! − z/7!)), cos d − 1 = z (−1/2! +
    // z (1/4! − z/6!)), in Estrin's form: (a + b z) + z² c, whose two
    // halves run side by side (a control period's stages are a chain, each
    // waiting on the last: this is on its critical path).
    const Pair z2 = zz * zz;
    const Pair low = Pair{-1.66666666666666666667e-01, -5.0e-01} +
                     zz * Pair{8.33333333333333333333e-03, 4.16666666666666666667e-02};  // 1/3!, 1/2!; 1/5!, 1/4!
    pq = low + z2 * Pair{-1.98412698412698412698e-04, -1.38888888888888888889e-03};    // 1/7!, 1/6!
  } else {
    // sin d = d + d z (−1/3! + z (1/5! − z (1/7! − z/9!))),
    // cos d − 1 = z (−1/2! + z (1/4! − z (1/6! − z/8!))).
    pq = Pair{2.75573192239858906526e-06, 2.48015873015873015873e-05};                 // 1/9!, 1/8!
    pq = Pair{-1.98412698412698412698e-04, -1.38888888888888888889e-03} + zz * pq;   // 1/7!, 1/6!
    pq = Pair{8.33333333333333333333e-03, 4.16666666666666666667e-02} + zz * pq;     // 1/5!, 1/4!
    pq = Pair{-1.66666666666666666667e-01, -5.0e-01} + zz * pq;                      // 1/3!, 1/2!
  }
  const double sin_d = d + d * z * pq[0];
  const double cos_d_m1 = z * pq[1];
  s = s_ref + (s_ref * cos_d_m1 + c_ref * sin_d);
  c = c_ref + (c_ref * cos_d_m1 - s_ref * sin_d);
}

}  // namespace impactsim::core
