// Shared fixtures for the core tests: random arms and states, and the
// compile-time size a run of n joints takes.
#pragma once

#include <random>
#include <type_traits>

#include "impactsim/core/arm.hpp"

namespace impactsim::core::testing {

inline ArmModel random_arm(int n, std::mt19937& rng, bool gravity) {
  std::uniform_real_distribution<double> len(0.3, 1.5), mass(0.5, 12.0), frac(0.1, 0.9),
      inertia(0.3, 2.0);
  ArmModel arm;
  for (int i = 0; i < n; ++i) {
    Link l;
    l.length = len(rng);
    l.mass = mass(rng);
    l.com = frac(rng) * l.length;
    l.inertia = inertia(rng) * l.mass * l.length * l.length / 12.0;
    arm.links.push_back(l);
  }
  if (gravity) arm.gravity = Vec2(0.3, -9.81);
  return arm;
}

inline JointVec random_vec(int n, std::mt19937& rng, double scale) {
  std::uniform_real_distribution<double> u(-scale, scale);
  JointVec v(n);
  for (int i = 0; i < n; ++i) v[i] = u(rng);
  return v;
}

inline JointVec degrees(std::initializer_list<double> values) {
  JointVec v(static_cast<int>(values.size()));
  int i = 0;
  for (double d : values) v[i++] = d * 3.14159265358979323846 / 180.0;
  return v;
}

// f(std::integral_constant<int, N>) at the size a run of n joints is
// compiled at on the fixed-size path (Eigen::Dynamic beyond it).
template <typename F>
void at_size(int n, F&& f) {
  switch (n) {
    case 2: f(std::integral_constant<int, 2>{}); break;
    case 3: f(std::integral_constant<int, 3>{}); break;
    case 4: f(std::integral_constant<int, 4>{}); break;
    case 5: f(std::integral_constant<int, 5>{}); break;
    case 6: f(std::integral_constant<int, 6>{}); break;
    case 7: f(std::integral_constant<int, 7>{}); break;
    default: f(std::integral_constant<int, Eigen::Dynamic>{});
  }
  static_assert(kMinFixedJoints == 2 && kMaxFixedJoints == 7, "a case for every fixed size above");
}

}  // namespace impactsim::core::testing
