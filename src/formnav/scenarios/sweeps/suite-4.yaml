# Safety suite, level 4: level 1 (three vehicles, one obstacle of any kind, perturbed starts,
# offsets and gains) perceived by the simulated LIDAR (270°, 0.5°, 10 m, 10 Hz) instead of
# the oracle: the obstacles are the ellipses fitted to the scans.  The paper's method and
# the robust preset on the same draws and seeds.  1,000 draws × 2 presets = 2,000 runs.
name: suite-4
scenario: avoid-formation
set: {time.duration: 200, perception.mode: lidar}
seed: 1304
seeds: 1
chunk: 100
space:
  variants:
    paper: {}
    robust: {preset: robust}
  samples: 1000
  random:
    fleet.leader.start.x: {uniform: [-2.0, 2.0]}
    fleet.leader.start.y: {uniform: [-2.0, 2.0]}
    fleet.leader.start.theta_deg: {uniform: [-30.0, 30.0]}
    fleet.followers.offset.0: {uniform: [-1.5, 1.5]}
    fleet.followers.offset.1: {uniform: [-1.5, 1.5]}
    control.gains.kd: {uniform: [0.5, 1.5]}
    control.gains.kl: {uniform: [1.1, 3.3]}
    control.gains.ko: {uniform: [4.0, 12.0]}
    control.gains.kx: {uniform: [0.05, 0.15]}
    formation.sfr.k_r: {uniform: [0.1, 0.5]}
    obstacles.0:
      choice:
        - {kind: ellipse, center: [30.0, 0.5], a: 3.0, b: 1.5, omega_deg: 30}
        - {kind: ellipse, center: [45.0, -1.0], a: 4.0, b: 1.0, omega_deg: -60}
        - {kind: circle, center: [35.0, 1.0], radius: 2.0}
        - {kind: circle, center: [55.0, -0.5], radius: 1.5}
        - {kind: rectangle, center: [40.0, 1.0], length: 4.0, width: 2.0, omega_deg: 20}
        - {kind: rectangle, center: [50.0, -2.0], length: 3.0, width: 1.5, omega_deg: -35}
        - {kind: polygon, vertices: [[38.0, -1.0], [42.0, -1.5], [43.0, 1.0], [39.0, 2.0]]}
        - {kind: polygon, vertices: [[56.0, 2.5], [60.0, 2.5], [60.0, -0.5], [58.5, -0.5], [58.5, 1.2], [56.0, 1.2]]}
