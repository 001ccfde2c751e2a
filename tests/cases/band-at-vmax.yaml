name: band-at-vmax
description: Column L, F1, F2 on a straight reference at 0.2 m/s; F2 sits at its node 24 m behind L, F1 (node 4 m behind L) starts 20 m behind F2, so it catches up at v_max = 1.5 m/s and enters F2's penalty band at full speed; psi is applied before the 1 m/s^2 limit, so it cannot brake within the 0.5 m band.
time: {dt: 0.01, duration: 40}
fleet:
  leader:
    id: L
    start: {x: 0.0, y: 0.0, theta_deg: 0, v: 0.2}
    target: {kind: line, x: 0.0, y: 0.0, theta_deg: 0, speed: 0.2}
    r_int: 1.8
  followers:
    vehicles:
      - {id: F1, r_int: 2.2, offset: [-40.0, 0.0]}
      - {id: F2, r_int: 2.0, offset: [0.0, 0.0]}
formation:
  initial: C
  shapes:
    C: {kind: explicit, nodes: [[-4.0, 0.0], [-24.0, 0.0]]}
penalty: {enabled: true, r_ext: 2.7, combine: min, scope: all}
