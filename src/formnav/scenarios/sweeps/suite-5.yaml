# Safety suite, level 5: the three vehicles through a walled corridor (`corridor`: 30 m
# long, entered at x = 30 m) of width 4, 5 or 6 m between the walls, from perturbed starts,
# offsets and gains.  The corridor trigger switches the triangle to its column when the
# free width ahead is too narrow.  300 draws per width × 3 widths × 2 presets = 1,800 runs.
name: suite-5
scenario: corridor
seed: 1305
seeds: 1
chunk: 100
space:
  variants:
    paper: {}
    robust: {preset: robust}
  zip:                    # the walls' centre lines at ±(width / 2 + 0.5 m)
    obstacles.0.center.1: [2.5, 3.0, 3.5]
    obstacles.1.center.1: [-2.5, -3.0, -3.5]
    obstacles.2.center.1: [2.5, 3.0, 3.5]
    obstacles.3.center.1: [-2.5, -3.0, -3.5]
    obstacles.4.center.1: [2.5, 3.0, 3.5]
    obstacles.5.center.1: [-2.5, -3.0, -3.5]
    obstacles.6.center.1: [2.5, 3.0, 3.5]
    obstacles.7.center.1: [-2.5, -3.0, -3.5]
    obstacles.8.center.1: [2.5, 3.0, 3.5]
    obstacles.9.center.1: [-2.5, -3.0, -3.5]
    obstacles.10.center.1: [2.5, 3.0, 3.5]
    obstacles.11.center.1: [-2.5, -3.0, -3.5]
  samples: 300
  random:
    fleet.leader.start.x: {uniform: [-2.0, 2.0]}
    fleet.leader.start.y: {uniform: [-1.0, 1.0]}
    fleet.leader.start.theta_deg: {uniform: [-15.0, 15.0]}
    fleet.followers.offset.0: {uniform: [-1.0, 1.0]}
    fleet.followers.offset.1: {uniform: [-1.0, 1.0]}
    control.gains.kd: {uniform: [0.5, 1.5]}
    control.gains.ko: {uniform: [4.0, 12.0]}
    formation.sfr.k_r: {uniform: [0.1, 0.5]}
