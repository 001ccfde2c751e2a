# The reconstruction ablation: the `paper` scenario under each choice the paper leaves open,
# one change at a time.  Run by examples/studies/reconstruction_ablation.py, which writes
# docs/studies/reconstruction-ablation.md's tables and figures.
name: reconstruction-ablation
scenario: paper
seed: 0
seeds: 1          # oracle perception has no noise: one run per variant (lidar: see below)
chunk: 4
space:
  variants:
    paper: {}
    curvature-ideal: {control.curvature_in_v: ideal}
    curvature-cc-only: {control.curvature_in_v: cc_only}
    eps-s-0.01: {control.eps_s: 0.01}
    eps-s-0.2: {control.eps_s: 0.2}
    field-literal: {avoidance.field: literal}
    mu0-0.5: {avoidance.mu0: 0.5}
    mu0-2: {avoidance.mu0: 2.0}
    k_r-0.1: {formation.sfr.k_r: 0.1}
    k_r-0.5: {formation.sfr.k_r: 0.5}
    h-dot-in-speed: {formation.sfr.h_dot_in_speed: true}
    penalty-product: {penalty.combine: product}
    penalty-front: {penalty.scope: front}
    limit-first: {penalty.order: limit_first}
    offset-zero: {fleet.followers.offset: [0.0, 0.0]}
    offset-large: {fleet.followers.offset: [2.0, -1.5]}
    lidar: {perception.mode: lidar}
    obstacle-north: {obstacles.0.center: [40.0, -0.5]}
    obstacle-rotated: {obstacles.0.omega_deg: -30}
    smooth-l: {formation.sfr.smooth_l: true}
    smooth-l-k_r-0.5: {formation.sfr.smooth_l: true, formation.sfr.k_r: 0.5}
