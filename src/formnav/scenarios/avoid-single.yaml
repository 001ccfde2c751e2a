name: avoid-single
description: One vehicle drives to a goal 60 m ahead round one elliptic obstacle on a limit cycle.
time: {dt: 0.01, duration: 100}
stop_rule: {enabled: true, d_stop: 0.5, d_pass: 1.0}
fleet:
  leader:
    id: L
    start: {x: 0.0, y: 0.0, theta_deg: 0, v: 0.0}
    target: {kind: static, x: 60.0, y: 0.0, theta_deg: 0}
    v_cap: 1.0
obstacles:
  - {kind: ellipse, center: [30.0, 0.5], a: 3.0, b: 1.5, omega_deg: 30}
lidar: {fov_deg: 270, resolution_deg: 0.5, max_range: 10.0, scan_every: 10}   # 10 Hz scans
perception: {mode: oracle}
avoidance: {margin: 1.0, field: normalised, mu0: 1.0, speed_factor: 0.5}
