name: avoid-formation
description: The paper's triangle F passes one elliptic obstacle, switching to the line Fn and back (SPEC §8.2 layout).
time: {dt: 0.01, duration: 130}
stop_rule: {enabled: true, d_stop: 0.5, d_pass: 1.0}
fleet:
  leader:
    id: L
    start: {x: 0.0, y: 0.0, theta_deg: 0, v: 0.0}
    target: {kind: static, x: 90.0, y: 0.0, theta_deg: 0}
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
obstacles:
  - {kind: ellipse, center: [40.0, 0.5], a: 3.0, b: 1.5, omega_deg: 30}
lidar: {fov_deg: 270, resolution_deg: 0.5, max_range: 10.0, scan_every: 10}   # 10 Hz scans
perception: {mode: oracle}
avoidance:
  margin: 1.0
  field: normalised
  mu0: 1.0
  speed_factor: 0.5
  reconfigure: {enabled: true, during: Fn, after: F}
