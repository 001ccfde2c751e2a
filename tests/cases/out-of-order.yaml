name: out-of-order
description: >-
  A column whose order the followers do not keep: F1 starts behind F3, and its node is the
  first behind the leader.  Once the leader stands on its goal, F2 and F3 stand on their
  nodes and F1 stands behind F3 for good; no forward motion passes a vehicle at rest in a
  column, and backing off only brings F1 back to the same place.
time: {dt: 0.01, duration: 150}
stop_rule: {enabled: true, d_stop: 0.5, d_pass: 1.0}
fleet:
  leader:
    id: L
    start: {x: 0.0, y: 0.0, theta_deg: 0.0, v: 0.0}
    target: {kind: static, x: 30.0, y: 0.0, theta_deg: 0}
    r_int: 1.8
    v_cap: 1.0
  followers:
    vehicles:
      - {id: F1, r_int: 2.2, offset: [-10.0, 0.0]}
      - {id: F2, r_int: 2.0}
      - {id: F3, r_int: 2.2}
    offset: [0.0, 0.0]
formation:
  initial: I
  shapes:
    I: {kind: explicit, nodes: [[-3.5, 0.0], [-7.0, 0.0], [-10.5, 0.0]]}
  sfr: {k_r: 0.3}
control:
  gains: {kd: 0.552, kl: 3.058, ko: 4.214, kx: 0.0767}
penalty: {enabled: true, r_ext: 2.7, combine: min, scope: all}
perception: {mode: oracle}
