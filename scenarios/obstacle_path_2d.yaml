# Case 1 with an obstacle on the way of robot 0 from (5, 10) to its place on the ring.
name: obstacle_path_2d
description: "Case 1 with an obstacle on robot 0's path to the ring: avoidance is exercised"
dim: 2
duration: 80.0
timestep: 0.001
robots:
  initial_positions: [[5, 10], [-5, 5], [-5, -5], [5, -10], [5, 0]]
  mass: 1.0
  ctrlrange: [-100, 100]
target:
  motion: {start: [3, 0], velocity: [0.1, 0]}
obstacles:
  - motion: {start: [4.8, 7.0]}
    radius: 0.5
outer:
  R: 5.0
  d: 2.0
  l: auto              # 2 R sin(pi/5)
  ring_order: auto
  gains: {ring: 2.0, radius: 2.0}
  chi: {mode: adaptive, rho: 0.1}
disturbance:
  - {kind: sine, amplitude: [0.5, 0.5], omega: [0.5, 0.7], until: 40}
  - {kind: constant, value: [2, 2], start: 40}
