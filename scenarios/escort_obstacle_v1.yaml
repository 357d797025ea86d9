# Escort-v1's default (scenario= picks any other): Case 1 for learning with an obstacle placed per seed on
# robot 0's way to the ring, so that every episode has avoidance to do. 20 ms control, 1,000 steps of 20 s.
name: escort_obstacle_v1
description: "Case 1 for learning with an obstacle on robot 0's path drawn per seed: 20 ms control, 20 s"
dim: 2
duration: 20.0
timestep: 0.001
control_decimation: 20
robots:
  initial_positions: [[5, 10], [-5, 5], [-5, -5], [5, -10], [5, 0]]
  mass: 1.0
  ctrlrange: [-100, 100]
obstacles:
  - motion: {start: [0, 0]}   # moved per seed by randomize.obstacle
    radius: 0.5
target:
  motion: {start: [3, 0], velocity: [0.1, 0]}
outer:
  R: 5.0
  d: 2.0
  l: auto
  ring_order: auto
  gains: {ring: 2.0, radius: 2.0}
  chi: {mode: adaptive, rho: 0.1}
disturbance:
  - {kind: sine, amplitude: [0.5, 0.5], omega: [0.5, 0.7], until: 10}
  - {kind: constant, value: [2, 2], start: 10}
randomize:
  jitter: 2.0
  disturbance: [0.5, 1.5]
  obstacle: {robot: 0, fraction: 0.5}
