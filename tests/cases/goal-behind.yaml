name: goal-behind
description: One vehicle at (0,0,0) with a static goal 20 m behind it, facing back (180 deg).
time: {dt: 0.01, duration: 300}
fleet:
  leader:
    id: L
    start: {x: 0.0, y: 0.0, theta_deg: 0, v: 0.0}
    target: {kind: static, x: -20.0, y: 0.0, theta_deg: 180}
