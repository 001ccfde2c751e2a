name: target-static
description: One vehicle drives from rest to the static pose (20, 5, 0) and stops there (SPEC check C8).
time: {dt: 0.01, duration: 60}
stop_rule: {enabled: true, d_stop: 0.25, d_pass: 1.0}
fleet:
  leader:
    id: L
    start: {x: 0.0, y: 0.0, theta_deg: 0, v: 0.0}
    target: {kind: static, x: 20.0, y: 5.0, theta_deg: 0}
