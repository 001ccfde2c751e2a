name: wedge-5
description: A leader and four followers in a staggered v pass three separated obstacles, each time switching to a single line and back to the v.
seed: 0
time: {dt: 0.01, duration: 215}
vehicle: {wheelbase: 2.6, v_min: 0.1, v_max: 1.5, gamma_max_deg: 30, a_max: 1.0}
stop_rule: {enabled: true, d_stop: 0.5, d_pass: 1.0}
fleet:
  leader:
    id: L
    start: {x: 0.0, y: 0.0, theta_deg: 0, v: 0.0}
    target: {kind: static, x: 170.0, y: 0.0, theta_deg: 0}
    r_int: 1.8
    v_cap: 1.0
  followers:
    # right arm 2.2 m, left arm 2.0 m (the paper's F1 and F2), all below R_ext = 2.7 m
    vehicles:
      - {id: F1, r_int: 2.2}
      - {id: F2, r_int: 2.0}
      - {id: F3, r_int: 2.2}
      - {id: F4, r_int: 2.0}
    offset: [1.0, 0.5]
formation:
  initial: V
  # staggered v: nodes (-3.5, -2), (-7, 2), (-10.5, -4), (-14, 4); the line has the same h
  # for every node, so each switch is a pure lateral move (a zipper)
  shapes:
    V: {kind: v, dh: 3.5, dl: 2.0}
    column: {kind: line, dh: 3.5}
  sfr: {k_r: 0.2}
penalty: {enabled: true, r_ext: 2.7, combine: min, scope: all}
# 50 m apart: the line is back to the v before the next obstacle is within D_max.  Each
# is off the start-goal line but within its enclosing ellipse enlarged by Mv + R_f = 5 m,
# so it hinders and the leader passes on the side of the line.
obstacles:
  - {kind: ellipse, center: [30.0, 4.8], a: 2.5, b: 1.5, omega_deg: 20}
  - {kind: rectangle, center: [80.0, -4.8], length: 3.0, width: 2.0, omega_deg: -20}
  - {kind: polygon, vertices: [[128.5, 3.8], [131.0, 3.2], [132.2, 5.4], [130.4, 6.8], [128.4, 6.0]]}
lidar: {fov_deg: 270, resolution_deg: 0.5, max_range: 10.0, scan_every: 10}
perception: {mode: oracle}
avoidance:
  margin: 1.0
  formation_margin: null     # R_f = max |l_i| of the v = 4 m: cycles enlarged by 5 m
  field: normalised
  mu0: 1.0
  speed_factor: 0.5
  reconfigure: {enabled: true, during: column, after: V}
