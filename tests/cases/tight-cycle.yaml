name: tight-cycle
description: One vehicle passes a long thin elliptic obstacle across its path; the limit cycle's end radius b'^2/a' = 1.25^2/7 = 0.22 m is far below the turning radius lb/tan(gamma_max) = 4.5 m.
time: {dt: 0.01, duration: 90}
stop_rule: {enabled: true, d_stop: 0.5, d_pass: 1.0}
fleet:
  leader:
    id: L
    start: {x: 0.0, y: 0.0, theta_deg: 0, v: 0.0}
    target: {kind: static, x: 50.0, y: 0.0, theta_deg: 0}
obstacles:
  - {kind: ellipse, center: [20.0, 2.0], a: 6.0, b: 0.25, omega_deg: 90}
perception: {mode: oracle}
avoidance: {margin: 1.0}
