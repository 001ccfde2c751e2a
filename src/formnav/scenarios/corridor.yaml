name: corridor
description: A 4 m wide passage between two walls that only the line formation fits; the switch to Fn is triggered by the free width ahead.
time: {dt: 0.01, duration: 140}
stop_rule: {enabled: true, d_stop: 0.5, d_pass: 1.0}
fleet:
  leader:
    id: L
    start: {x: 0.0, y: 0.0, theta_deg: 0, v: 0.0}
    target: {kind: static, x: 100.0, y: 0.0, theta_deg: 0}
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
# two walls of 5 m x 1 m blocks from x = 30 to 60 m, inner faces at y = +-2 m
obstacles:
  - {kind: rectangle, center: [32.5, 2.5], length: 5.0, width: 1.0}
  - {kind: rectangle, center: [32.5, -2.5], length: 5.0, width: 1.0}
  - {kind: rectangle, center: [37.5, 2.5], length: 5.0, width: 1.0}
  - {kind: rectangle, center: [37.5, -2.5], length: 5.0, width: 1.0}
  - {kind: rectangle, center: [42.5, 2.5], length: 5.0, width: 1.0}
  - {kind: rectangle, center: [42.5, -2.5], length: 5.0, width: 1.0}
  - {kind: rectangle, center: [47.5, 2.5], length: 5.0, width: 1.0}
  - {kind: rectangle, center: [47.5, -2.5], length: 5.0, width: 1.0}
  - {kind: rectangle, center: [52.5, 2.5], length: 5.0, width: 1.0}
  - {kind: rectangle, center: [52.5, -2.5], length: 5.0, width: 1.0}
  - {kind: rectangle, center: [57.5, 2.5], length: 5.0, width: 1.0}
  - {kind: rectangle, center: [57.5, -2.5], length: 5.0, width: 1.0}
lidar: {fov_deg: 270, resolution_deg: 0.5, max_range: 15.0, scan_every: 10}   # sees the corridor 15 m ahead
perception: {mode: oracle}
avoidance:
  detect_range: 10.0
  corridor: {enabled: true, lookahead: 15.0, probe_width: 6.0, margin: 0.5, during: Fn, after: F}
  reconfigure: {enabled: true, during: Fn, after: F}
