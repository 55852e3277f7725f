# Beyond the paper: a 5-link arm under gravity, a quintic rest-to-rest path
# into a tilted wall, bouncing off it (on_impact: rebound) until it settles
# into sustained contact or the run ends.
name: five-link-gravity-rebound
arm:
  links:
    - {length: 0.6, mass: 6.0}
    - {length: 0.5, mass: 5.0}
    - {length: 0.4, mass: 4.0}
    - {length: 0.3, mass: 2.0, com: 0.12}
    - {length: 0.2, mass: 1.0}
  gravity: [0, -9.81]
initial: {theta_deg: [100, -40, -30, -20, -10]}
trajectory:
  quintic: {end_point: [1.6, 0.3], duration: 1.5}
walls:
  # A wall tilted by 20 degrees from the vertical, normal pointing back at the arm.
  - {point: [1.2, 0.0], normal: [-0.9396926207859084, 0.3420201433256687], restitution: 0.6}
controller:
  preset: proposed
  kappa: 1.0e3
  kappa_mode: bounded
  torque_limit: [600, 400, 250, 120, 60]
simulation: {dt: 0.001, duration: 3.0, on_impact: rebound}
