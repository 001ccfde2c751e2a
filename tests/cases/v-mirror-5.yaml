name: v-mirror-5
description: Leader and four followers in a v on a straight moving reference; at 20 s the v is mirrored (every follower crosses to the other side); the pairs freeze under the penalty but the outer pair, crossing 8 m at v_max, collides first.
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
  initial: V
  shapes:
    V:  {kind: explicit, nodes: [[-4.0, -2.0], [-4.0, 2.0], [-8.0, -4.0], [-8.0, 4.0]]}
    Vm: {kind: explicit, nodes: [[-4.0, 2.0], [-4.0, -2.0], [-8.0, 4.0], [-8.0, -4.0]]}
  switches:
    - {at_s: 20, to: Vm}
  sfr: {k_r: 0.2}
penalty: {enabled: true, r_ext: 2.7, combine: min, scope: all}
