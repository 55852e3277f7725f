# A 4-link arm (0.75 m, 7.5 kg thin rods) moving its tip from (0.75, 1.5)
# into the wall x = 1.6.
name: robust-four-link
arm:
  links:
    - {length: 0.75, mass: 7.5}
    - {length: 0.75, mass: 7.5}
    - {length: 0.75, mass: 7.5}
    - {length: 0.75, mass: 7.5}
initial: {theta_deg: [150, -60, -60, -30]}
trajectory:
  bang_bang: {acceleration: [2, -2], duration: 1.6}
walls:
  - {point: [1.6, 0], normal: [-1, 0], restitution: 0.9}
controller: {preset: robust, torque_limit: [1000, 1000, 1000, 1000]}
