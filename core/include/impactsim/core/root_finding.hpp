// Locating the instant a smooth scalar function crosses zero inside a step.
#pragma once

namespace impactsim::core {

// First zero of f on [a, b] given f(a) = fa > 0 and f(b) = fb < 0: the
// Illinois variant of regula falsi, with a bisection whenever an iteration
// fails to halve the bracket, until the bracket is narrower than `tolerance`.
// Returns a time at which f is within the bracket's width of its zero.
// (f is smooth over one control period, so the crossing is unique in practice.)
template <typename F>
double locate_crossing(F&& f, double a, double fa, double b, double fb, double tolerance) {
  if (!(fa > 0.0)) return a;
  if (!(fb < 0.0)) return b;
  int stale_side = 0;  // −1: a kept twice, +1: b kept twice (Illinois halving)
  for (int iter = 0; iter < 200 && (b - a) > tolerance; ++iter) {
    const double width = b - a;
    double m = b - fb * (b - a) / (fb - fa);
    if (!(m > a && m < b)) m = 0.5 * (a + b);
    const double fm = f(m);
    if (fm == 0.0) return m;
    if (fm > 0.0) {
      a = m;
      fa = fm;
      if (stale_side == 1) fb *= 0.5;
      stale_side = 1;
    } else {
      b = m;
      fb = fm;
      if (stale_side == -1) fa *= 0.5;
      stale_side = -1;
    }
    if (b - a > 0.5 * width) {
      // Slow progress: bisect once.
      const double mid = 0.5 * (a + b);
      const double fmid = f(mid);
      if (fmid == 0.0) return mid;
      if (fmid > 0.0) {
        a = mid;
        fa = fmid;
      } else {
        b = mid;
        fb = fmid;
      }
    }
  }
  return 0.5 * (a + b);
}

}  // namespace impactsim::core
