name: target-circle
description: One vehicle tracks a target on a 10 m circle at 1 m/s from a (-1, -0.5) m offset (SPEC check C5).
time: {dt: 0.01, duration: 60}
fleet:
  leader:
    id: L
    start: {x: -1.0, y: -0.5, theta_deg: 0, v: 1.0}
    target: {kind: circle, center: [0.0, 10.0], radius: 10.0, speed: 1.0, direction: left, phase_deg: -90}
