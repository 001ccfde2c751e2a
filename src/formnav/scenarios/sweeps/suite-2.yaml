# Safety suite, level 2: five vehicles in a staggered v past three obstacles (wedge-5),
# each switching to a column and back, from perturbed starts, offsets, gains and obstacle
# positions.  The paper's method and the robust preset on the same draws and seeds.
# 1,000 draws × 2 presets = 2,000 runs.
name: suite-2
scenario: wedge-5
seed: 1302
seeds: 1
chunk: 100
space:
  variants:
    paper: {}
    robust: {preset: robust}
  samples: 1000
  random:
    fleet.leader.start.y: {uniform: [-2.0, 2.0]}
    fleet.leader.start.theta_deg: {uniform: [-30.0, 30.0]}
    fleet.followers.offset.0: {uniform: [-1.5, 1.5]}
    fleet.followers.offset.1: {uniform: [-1.5, 1.5]}
    control.gains.kd: {uniform: [0.5, 1.5]}
    control.gains.ko: {uniform: [4.0, 12.0]}
    formation.sfr.k_r: {uniform: [0.1, 0.5]}
    obstacles.0.center.1: {uniform: [2.0, 6.0]}
    obstacles.1.center.1: {uniform: [-6.0, -2.0]}
