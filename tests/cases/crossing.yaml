name: crossing
description: >-
  The paper's triangle switches to its column while it passes a circle (a draw of the
  safety suite's level 1). Both followers head for the centre line at once, each ends in
  the other's forward half-plane, and under the yield rule both stop at F2's R_int, for
  good: a mutual wait that no forward motion can leave once they stand.
time: {dt: 0.01, duration: 200}
stop_rule: {enabled: true, d_stop: 0.5, d_pass: 1.0}
fleet:
  leader:
    id: L
    start: {x: 0.016, y: 1.956, theta_deg: -27.576, v: 0.0}
    target: {kind: static, x: 90.0, y: 0.0, theta_deg: 0}
    r_int: 1.8
    v_cap: 1.0
  followers:
    vehicles:
      - {id: F1, r_int: 2.2}
      - {id: F2, r_int: 2.0}
    offset: [0.759, 1.118]
formation:
  initial: F
  shapes:
    F: {kind: explicit, nodes: [[-4.0, -2.0], [-4.0, 2.0]]}
    Fn: {kind: explicit, nodes: [[-6.0, 0.0], [-3.0, 0.0]]}
  sfr: {k_r: 0.443}
control:
  gains: {kd: 0.552, kl: 3.058, ko: 4.214, kx: 0.0767}
penalty: {enabled: true, r_ext: 2.7, combine: min, scope: all}
obstacles:
  - {kind: circle, center: [35.0, 1.0], radius: 2.0}
perception: {mode: oracle}
avoidance:
  margin: 1.0
  field: normalised
  mu0: 1.0
  speed_factor: 0.5
  reconfigure: {enabled: true, during: Fn, after: F}
