name: formation-large
description: Twenty vehicles in a v formation switch to a single line at 30 s on the way to a goal 200 m ahead.
time: {dt: 0.01, duration: 240}
stop_rule: {enabled: true, d_stop: 0.5, d_pass: 1.0}
fleet:
  leader:
    id: L
    start: {x: 0.0, y: 0.0, theta_deg: 0, v: 0.0}
    target: {kind: static, x: 200.0, y: 0.0, theta_deg: 0}
    r_int: 1.8
    v_cap: 1.0
  followers:
    count: 19
    # right arm 2.2 m, left arm 2.0 m, as the paper's F1 and F2
    r_int: [2.2, 2.0, 2.2, 2.0, 2.2, 2.0, 2.2, 2.0, 2.2, 2.0,
            2.2, 2.0, 2.2, 2.0, 2.2, 2.0, 2.2, 2.0, 2.2]
    offset: [1.0, 0.5]
formation:
  initial: V
  shapes:
    V: {kind: v, dh: 3.5, dl: 2.0}
    column: {kind: line, dh: 3.5}
  switches:
    - {at_s: 30, to: column}
  sfr: {k_r: 0.2}
penalty: {enabled: true, r_ext: 2.7, combine: min, scope: all}
