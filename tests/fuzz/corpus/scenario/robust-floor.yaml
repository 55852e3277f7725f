# The paper's arm and path, against a floor instead of the wall: the plane
# y = 0.4 with normal [0, 1], reached late in the deceleration phase.
name: robust-floor
initial: {theta_deg: [180, -90, 0]}
trajectory:
  bang_bang: {acceleration: [3, -2], duration: 2.0}
walls:
  - {point: [0, 0.4], normal: [0, 1], restitution: 0.9}
controller: {preset: robust}
