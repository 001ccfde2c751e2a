name: deadlock-5
description: Leader and four followers in two columns (nodes at l = -2 and +2) on a straight moving reference; at 20 s the sides are swapped, each pair meets in the middle, the R_int = 2.2 follower stops (psi = 0) and its R_int = 2.0 partner creeps to a standstill beside it, for good.
time: {dt: 0.01, duration: 120}
fleet:
  leader:
    id: L
    start: {x: 0.0, y: 0.0, theta_deg: 0, v: 0.75}
    target: {kind: line, x: 0.0, y: 0.0, theta_deg: 0, speed: 0.75}
    r_int: 1.8
  followers:
    vehicles:
      - {id: F1, r_int: 2.2}
      - {id: F2, r_int: 2.0}
      - {id: F3, r_int: 2.2}
      - {id: F4, r_int: 2.0}
    offset: [1.0, 0.5]
formation:
  initial: A
  shapes:
    A: {kind: explicit, nodes: [[-4.0, -2.0], [-4.0, 2.0], [-8.0, -2.0], [-8.0, 2.0]]}
    B: {kind: explicit, nodes: [[-4.0, 2.0], [-4.0, -2.0], [-8.0, 2.0], [-8.0, -2.0]]}
  switches:
    - {at_s: 20, to: B}
  sfr: {k_r: 0.2}
penalty: {enabled: true, r_ext: 2.7, combine: min, scope: all}
