name: sweep-through
description: The paper's triangle F (no reconfiguration) passes a long elliptic obstacle on the way to a goal off to the right; once the leader leaves its limit cycle it turns toward the goal, the left wing node (F2, l = +2) swings through the obstacle and F2's footprint touches it.
time: {dt: 0.01, duration: 130}
stop_rule: {enabled: true, d_stop: 0.5, d_pass: 1.0}
fleet:
  leader:
    id: L
    start: {x: 0.0, y: 0.0, theta_deg: 0, v: 0.0}
    target: {kind: static, x: 88.0, y: -8.0, theta_deg: 0}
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
  sfr: {k_r: 0.2}
penalty: {enabled: true, r_ext: 2.7, combine: min, scope: all}
obstacles:
  - {kind: ellipse, center: [40.0, 1.3], a: 10.0, b: 1.2, omega_deg: 30}
perception: {mode: oracle}
avoidance:
  margin: 1.0
  reconfigure: {enabled: false}
