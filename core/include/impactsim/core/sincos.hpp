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

}  // namespace impactsim::core
