name: cluttered
description: The paper's three UGVs cross a field of nine separated obstacles of mixed shapes, avoiding one at a time and switching F -> Fn -> F at each.
seed: 0
time: {dt: 0.01, duration: 265}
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
    target: {kind: static, x: 210.0, y: 0.0, theta_deg: 0}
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
# Five obstacles on the way (x = 25, 60, 95, 130, 165 m), alternately north and south of
# the start-goal line, each close enough to it to hinder (the line crosses its enclosing
# ellipse enlarged by Mv + R_f = 3 m) but off it, so the leader passes on the side of the
# line and is not pulled back across the obstacle afterwards; four more off the way
# (|y| = 9 m).  No two enlarged ellipses overlap (SPEC 6.3: one obstacle at a time).
obstacles:
  - {kind: circle, center: [25.0, 3.3], radius: 1.5}
  - {kind: ellipse, center: [42.0, 9.0], a: 2.5, b: 1.2, omega_deg: 40}
  - {kind: ellipse, center: [60.0, -3.4], a: 3.0, b: 1.2, omega_deg: -25}
  - {kind: rectangle, center: [78.0, -9.0], length: 3.0, width: 2.0, omega_deg: 10}
  - {kind: rectangle, center: [95.0, 3.4], length: 3.0, width: 1.8, omega_deg: 35}
  - {kind: polygon, vertices: [[110.5, 8.0], [113.5, 7.6], [114.0, 10.0], [112.0, 11.2], [110.2, 10.0]]}
  - {kind: polygon, vertices: [[128.5, -6.1], [131.5, -6.3], [132.0, -3.6], [130.0, -2.6], [128.0, -3.8]]}
  - {kind: circle, center: [148.0, -9.0], radius: 1.8}
  - {kind: circle, center: [165.0, 3.1], radius: 1.3}
lidar: {fov_deg: 270, resolution_deg: 0.5, max_range: 10.0, scan_every: 10}
perception: {mode: oracle}
avoidance:
  margin: 1.0
  formation_margin: 2.0
  field: normalised
  mu0: 1.0
  speed_factor: 0.5
  reconfigure: {enabled: true, during: Fn, after: F}
