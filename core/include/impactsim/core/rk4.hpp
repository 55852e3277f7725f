// One classical RK4 step on (θ, θ̇) — the one the simulator integrates with,
// on the fixed-size plant (zero-order hold) and with the controller in every
// stage (per-stage hold) alike.
#pragma once

namespace impactsim::core {

// From (θ, θ̇) with θ̈ = a0 over h. `acceleration(θ, θ̇, s, θ̈)` writes θ̈ at
// the stage s·h into the step (s = 0.5, 0.5, 1).
template <typename Vec, typename Acceleration>
void rk4_step(const Vec& th, const Vec& thd, const Vec& a0, double h, Acceleration&& acceleration,
              Vec& th_out, Vec& thd_out) {
  Vec acc = a0;
  Vec dth_sum = thd, dthd_sum = a0;
  Vec th_stage = th + 0.5 * h * thd;
  Vec thd_stage = thd + 0.5 * h * a0;
  acceleration(th_stage, thd_stage, 0.5, acc);  // k2
  dth_sum += 2.0 * thd_stage;
  dthd_sum += 2.0 * acc;
  th_stage = th + 0.5 * h * thd_stage;
  thd_stage = thd + 0.5 * h * acc;
  acceleration(th_stage, thd_stage, 0.5, acc);  // k3
  dth_sum += 2.0 * thd_stage;
  dthd_sum += 2.0 * acc;
  th_stage = th + h * thd_stage;
  thd_stage = thd + h * acc;
  acceleration(th_stage, thd_stage, 1.0, acc);  // k4
  dth_sum += thd_stage;
  dthd_sum += acc;
  th_out = th + (h / 6.0) * dth_sum;
  thd_out = thd + (h / 6.0) * dthd_sum;
}

}  // namespace impactsim::core
