# Case 2 with the obstacle placed where robot 2 passes at about t = 80 s in the paper
# case (about 8 m from any robot there), so that task 1 fires and avoidance is measured.
name: obstacle_path_3d
description: "Case 2 with the obstacle moved onto robot 2's path (near t = 80 s): avoidance is exercised"
dim: 3
duration: 200.0
timestep: 0.001
seed: 0
robots:
  initial_positions: [[-10, 1, 0], [-1, -10, 0.3], [10, 0, 1], [0, 0.5, 10], [0, 10, 0.3], [0, 0, -10]]
  mass: 1.0
  ctrlrange: [-100, 100]
target:
  motion: {start: [0, 3, 0], velocity: [0.1, 0.1, 0], amplitude: [0, 0, 1], omega: [0, 0, 0.1]}
obstacles:
  - motion: {start: [12.2, 8.6, 1.2]}
    radius: 0.5
outer:
  R: 5.0
  d: 2.0
  l: auto              # sqrt(2) R, octahedron
  ring_order: auto     # index order in 3D
  gains: {ring: 2.0, radius: 2.0}
  chi: {mode: adaptive, rho: 0.1}
disturbance:
  - {kind: sine, amplitude: [0.5, 0.5, 0.5], omega: [0.5, 0.7, 0.5], phase: [0, 0, 1.5707963267948966]}
noise:
  position_std: 0.2
