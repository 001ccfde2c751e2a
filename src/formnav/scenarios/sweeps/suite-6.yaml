# Safety suite, level 6: the three vehicles on a curved leader path (`urban`: a street route
# with two rounded 90° turns between building blocks, past two parked cars), from perturbed
# starts, offsets and gains, and a path speed of 0.6-1.0 m/s.  The paper's method and the
# robust preset on the same draws and seeds.  500 draws × 2 presets = 1,000 runs.
name: suite-6
scenario: urban
seed: 1306
seeds: 1
chunk: 100
space:
  variants:
    paper: {}
    robust: {preset: robust}
  samples: 500
  random:
    fleet.leader.start.x: {uniform: [-2.0, 2.0]}
    fleet.leader.start.y: {uniform: [-1.0, 1.0]}
    fleet.leader.start.theta_deg: {uniform: [-15.0, 15.0]}
    fleet.leader.target.speed: {uniform: [0.6, 1.0]}
    fleet.followers.offset.0: {uniform: [-1.5, 1.5]}
    fleet.followers.offset.1: {uniform: [-1.5, 1.5]}
    control.gains.kd: {uniform: [0.5, 1.5]}
    control.gains.ko: {uniform: [4.0, 12.0]}
    formation.sfr.k_r: {uniform: [0.1, 0.5]}
