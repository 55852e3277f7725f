# The paper's scenario under the qp preset with per-joint impact bounds
# (not the paper's; docs/impulse-floor.md, "The qp preset"): the torque QP's
# impact-ready constraints keep the predicted impulsive joint torques
# |(J^T n F)_i| within impulse_limit (here 60 % of what qp meets the wall
# with unbounded), slowing the approach as the wall nears at the braking
# controller.impact_braking counts on. Expect 8.1 N*s instead of 15.4, the
# tip ~8 cm behind the plan, and joint 2 at its bound to the one-period
# prediction's error (a warning says by how much).
name: qp-impact-bounds
arm:
  links:
    - {length: 1.0, mass: 10.0, impulse_limit: 6.15}
    - {length: 1.0, mass: 10.0, impulse_limit: 3.06}
    - {length: 1.0, mass: 10.0, impulse_limit: 9.07}
initial: {theta_deg: [180, -90, 0]}
trajectory:
  bang_bang: {acceleration: [3, -2], duration: 2.0}
walls:
  - {point: [1, 0], normal: [-1, 0], restitution: 0.9}
controller:
  preset: qp
  impact_braking: 10      # m/s^2, the default
  kp: [256, 256]
  kv: [32, 32]
  torque_limit: [1000, 1000, 1000]
simulation: {dt: 0.001, integrator: rk4, control_hold: zoh, duration: 2.0, on_impact: stop}
