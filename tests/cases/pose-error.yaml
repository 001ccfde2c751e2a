name: pose-error
description: >-
  The paper's triangle passes an ellipse while every vehicle's own pose estimate is off by
  5 cm / 0.5 deg (Gauss-Markov, 1 s), the leader's state reaches the followers 0.1 s late
  with a fifth of the messages lost, and the actuators lag (a draw of the safety suite's
  level 3). The spacing rules see only the estimates: without a margin for their error,
  a pair spends 2.8 s closer than R_int while their estimates keep it.
seed: 678710177
time: {dt: 0.01, duration: 200}
stop_rule: {enabled: true, d_stop: 0.5, d_pass: 1.0}
fleet:
  leader:
    id: L
    start: {x: 1.8692080639733386, y: 0.32404028276544583, theta_deg: -5.046209579087908, v: 0.0}
    target: {kind: static, x: 90.0, y: 0.0, theta_deg: 0}
    r_int: 1.8
    v_cap: 1.0
  followers:
    vehicles:
      - {id: F1, r_int: 2.2}
      - {id: F2, r_int: 2.0}
    offset: [-0.24380148454495654, 0.6652768612583211]
formation:
  initial: F
  shapes:
    F: {kind: explicit, nodes: [[-4.0, -2.0], [-4.0, 2.0]]}
    Fn: {kind: explicit, nodes: [[-6.0, 0.0], [-3.0, 0.0]]}
  sfr: {k_r: 0.2924775240622185}
control:
  gains: {kd: 0.5066771476121006, kl: 2.510377050943046, ko: 7.542151008661896, kx: 0.058042732576690494}
penalty: {enabled: true, r_ext: 2.7, combine: min, scope: all}
obstacles:
  - {kind: ellipse, center: [30.0, 0.5], a: 3.0, b: 1.5, omega_deg: 30}
perception: {mode: oracle}
avoidance:
  margin: 1.0
  field: normalised
  mu0: 1.0
  speed_factor: 0.5
  reconfigure: {enabled: true, during: Fn, after: F}
faults:
  localization: {sigma_xy: 0.05, sigma_theta_deg: 0.5, tau: 1.0}
  leader_link: {delay: 0.1, loss: 0.2, max_age: 1.0}
  actuator: {tau_v: 0.1, tau_gamma: 0.05}
