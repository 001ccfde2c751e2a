name: urban
description: Three UGVs in F follow a street route with two turns (a path target with rounded corners) between building blocks and past two parked cars.
seed: 0
time: {dt: 0.01, duration: 230}
vehicle: {wheelbase: 2.6, v_min: 0.1, v_max: 1.5, gamma_max_deg: 30, a_max: 1.0}
control:
  gains: {kd: 1.0, kl: 2.2, ko: 8.0, kx: 0.1, krt: 0.01, ktheta: 0.6}
  eps_s: 0.05
  curvature_in_v: applied
stop_rule: {enabled: true, d_stop: 0.5, d_pass: 1.0}
fleet:
  leader:
    id: L
    start: {x: 0.0, y: 0.0, theta_deg: 0, v: 0.0}
    # east along the street y = 0, left (north) into x = 58, right (east) into y = 48;
    # corners rounded with 10 m arcs; the target stops at the last waypoint
    target:
      kind: path
      waypoints: [[0.0, 0.0], [58.0, 0.0], [58.0, 48.0], [106.0, 48.0]]
      speed: 0.8
      turn_radius: 10.0
    r_int: 1.8
    v_cap: 1.0
  followers:
    vehicles:
      - {id: F1, r_int: 2.2}
      - {id: F2, r_int: 2.0}
    offset: [1.0, 0.5]
formation:
  initial: F
  shapes:
    F: {kind: explicit, nodes: [[-4.0, -2.0], [-4.0, 2.0]]}
    Fn: {kind: explicit, nodes: [[-6.0, 0.0], [-3.0, 0.0]]}
  sfr: {k_r: 0.2}
penalty: {enabled: true, r_ext: 2.7, combine: min, scope: all}
# Streets 16 m wide on a 24 m grid (centre lines x = 10, 34, 58, 82, 106 and y = 0, 24,
# 48), blocks 8 m x 8 m.  A block's enclosing ellipse is a circle of radius 8/sqrt(2) =
# 5.66 m; enlarged by Mv + R_f = 3 m it stays 3.3 m clear of every centre line, so no
# building hinders a fleet that keeps to the street.  Two cars (4 m x 1.8 m) are parked
# at the kerb, 5 m off the centre line: outside the 4.8 m wide F, and not hindering
# (their enclosing ellipses enlarged by 3 m reach 4.27 m from their centres).  A car
# in the lane would be avoided, but with a moving (path) goal the leader then kept
# orbiting it: the cars are left out of the way on purpose.
obstacles:
  - {kind: rectangle, center: [-2.0, -12.0], length: 8.0, width: 8.0}
  - {kind: rectangle, center: [22.0, -12.0], length: 8.0, width: 8.0}
  - {kind: rectangle, center: [46.0, -12.0], length: 8.0, width: 8.0}
  - {kind: rectangle, center: [70.0, -12.0], length: 8.0, width: 8.0}
  - {kind: rectangle, center: [-2.0, 12.0], length: 8.0, width: 8.0}
  - {kind: rectangle, center: [22.0, 12.0], length: 8.0, width: 8.0}
  - {kind: rectangle, center: [46.0, 12.0], length: 8.0, width: 8.0}
  - {kind: rectangle, center: [70.0, 12.0], length: 8.0, width: 8.0}
  - {kind: rectangle, center: [46.0, 36.0], length: 8.0, width: 8.0}
  - {kind: rectangle, center: [70.0, 36.0], length: 8.0, width: 8.0}
  - {kind: rectangle, center: [94.0, 36.0], length: 8.0, width: 8.0}
  - {kind: rectangle, center: [118.0, 36.0], length: 8.0, width: 8.0}
  - {kind: rectangle, center: [46.0, 60.0], length: 8.0, width: 8.0}
  - {kind: rectangle, center: [70.0, 60.0], length: 8.0, width: 8.0}
  - {kind: rectangle, center: [94.0, 60.0], length: 8.0, width: 8.0}
  - {kind: rectangle, center: [118.0, 60.0], length: 8.0, width: 8.0}
  - {kind: rectangle, center: [34.0, -5.0], length: 4.0, width: 1.8}
  - {kind: rectangle, center: [82.0, 43.0], length: 4.0, width: 1.8}
lidar: {fov_deg: 270, resolution_deg: 0.5, max_range: 10.0, scan_every: 10}
perception: {mode: oracle}
avoidance:
  margin: 1.0
  formation_margin: 2.0
  field: normalised
  mu0: 1.0
  speed_factor: 0.5
  reconfigure: {enabled: true, during: Fn, after: F}
