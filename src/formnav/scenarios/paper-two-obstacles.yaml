name: paper-two-obstacles
description: The paper scenario with a second obstacle at (75, -2) and the goal at (110, 0) (SPEC §8.2 variant).
seed: 0
time: {dt: 0.01, duration: 160}
vehicle: {wheelbase: 2.6, v_min: 0.1, v_max: 1.5, gamma_max_deg: 30, a_max: 1.0}
control:
  gains: {kd: 1.0, kl: 2.2, ko: 8.0, kx: 0.1, krt: 0.01, ktheta: 0.6}
  eps_s: 0.05
  curvature_in_v: applied
stop_rule: {enabled: true, d_stop: 0.5, d_pass: 1.0}   # leader's goal: d < 0.5 m (SPEC §9)
fleet:
  leader:
    id: L
    start: {x: 0.0, y: 0.0, theta_deg: 0, v: 0.0}
    target: {kind: static, x: 110.0, y: 0.0, theta_deg: 0}
    r_int: 1.8
    v_cap: 1.0                 # leader cap in target reaching (SPEC §9 assumption)
  followers:
    vehicles:
      - {id: F1, r_int: 2.2}
      - {id: F2, r_int: 2.0}
    offset: [1.0, 0.5]         # vehicle minus node, world frame (paper)
formation:
  initial: F
  shapes:
    F: {kind: explicit, nodes: [[-4.0, -2.0], [-4.0, 2.0]]}
    Fn: {kind: explicit, nodes: [[-6.0, 0.0], [-3.0, 0.0]]}
  sfr: {k_r: 0.2}
penalty: {enabled: true, r_ext: 2.7, combine: min, scope: all}
obstacles:
  - {kind: ellipse, center: [40.0, 0.5], a: 3.0, b: 1.5, omega_deg: 30}
  - {kind: ellipse, center: [75.0, -2.0], a: 2.0, b: 1.0, omega_deg: -45}
lidar: {fov_deg: 270, resolution_deg: 0.5, max_range: 10.0, scan_every: 10}   # D_max = 10 m
perception: {mode: oracle}     # perfect perception (SPEC §9); `lidar` detects from scans
avoidance:
  margin: 1.0                  # Mv
  formation_margin: 2.0        # R_f = 2 m (paper)
  field: normalised
  mu0: 1.0
  speed_factor: 0.5            # vT = vmax / 2 (paper)
  reconfigure: {enabled: true, during: Fn, after: F}
