name: target-line
description: One vehicle tracks a target moving straight at 1 m/s from a (-1, -0.5) m offset (SPEC check C4).
time: {dt: 0.01, duration: 60}
fleet:
  leader:
    id: L
    start: {x: -1.0, y: -0.5, theta_deg: 0, v: 1.0}
    target: {kind: line, x: 0.0, y: 0.0, theta_deg: 0, speed: 1.0}
