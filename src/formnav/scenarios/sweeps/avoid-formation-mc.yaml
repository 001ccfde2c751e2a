# A Monte Carlo of avoid-formation: where does the paper's method fail, and how does the SFR
# rate change it?  `formnav sweep avoid-formation-mc -o out/sweeps/mc`, then
# `formnav sweep report out/sweeps/mc`.  3 rates × 100 draws = 300 runs of 200 s.
name: avoid-formation-mc
scenario: avoid-formation
set: {time.duration: 200}
seed: 2026
seeds: 1
chunk: 50
space:
  grid:
    formation.sfr.k_r: [0.1, 0.2, 0.5]
  samples: 100
  random:
    fleet.leader.start.y: {uniform: [-2.0, 2.0]}
    fleet.leader.start.theta_deg: {uniform: [-30.0, 30.0]}
    fleet.followers.offset: {choice: [[1.0, 0.5], [0.0, 0.0], [-1.5, 1.5], [1.5, -1.5]]}
    control.gains.kd: {uniform: [0.5, 1.5]}
    obstacles.0.center: {choice: [[30.0, 0.5], [40.0, 0.5], [40.0, -1.0], [50.0, 1.5], [60.0, 0.0]]}
    obstacles.0.omega_deg: {uniform: [-90.0, 90.0]}
