name: formation-switch
description: Triangle F to line Fn at 20 s and back to F at 60 s while the leader follows a gentle S-curve.
time: {dt: 0.01, duration: 110}
fleet:
  leader:
    id: L
    start: {x: 0.0, y: 0.0, theta_deg: 20.66, v: 0.75}
    target: {kind: sine, x: 0.0, y: 0.0, theta_deg: 0, speed: 0.75, amplitude: 3.0, wavelength: 50.0}
    r_int: 1.8
  followers:
    vehicles:
      - {id: F1, r_int: 2.2}
      - {id: F2, r_int: 2.0}
    offset: [1.0, 0.5]
formation:
  initial: F
  shapes:
    F: {kind: explicit, nodes: [[-4.0, -2.0], [-4.0, 2.0]]}
    Fn: {kind: explicit, nodes: [[-6.0, 0.0], [-3.0, 0.0]]}
  switches:
    - {at_s: 20, to: Fn}
    - {at_s: 60, to: F}
  sfr: {k_r: 0.2}
penalty: {enabled: true, r_ext: 2.7, combine: min, scope: all}
