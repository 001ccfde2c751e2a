name: formation-straight
description: Three vehicles in the paper's triangle F; the leader drives to a static goal 80 m ahead, no obstacles.
time: {dt: 0.01, duration: 110}
stop_rule: {enabled: true, d_stop: 0.5, d_pass: 1.0}
fleet:
  leader:
    id: L
    start: {x: 0.0, y: 0.0, theta_deg: 0, v: 0.0}
    target: {kind: static, x: 80.0, y: 0.0, theta_deg: 0}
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
penalty: {enabled: true, r_ext: 2.7, combine: min, scope: all}
