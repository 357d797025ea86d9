# Case 1 losing a robot: the ring closes over the other four, l = 2R sin(pi/4).
name: robot_lost_2d
description: "Case 1 with robot 3 lost at t = 30 s: four robots re-space"
dim: 2
duration: 80.0
timestep: 0.001
robots:
  initial_positions: [[5, 10], [-5, 5], [-5, -5], [5, -10], [5, 0]]
  mass: 1.0
  ctrlrange: [-100, 100]
target:
  motion: {start: [3, 0], velocity: [0.1, 0]}
outer:
  R: 5.0
  d: 2.0
  l: auto
  gains: {ring: 2.0, radius: 2.0}
  chi: {mode: adaptive, rho: 0.1}
disturbance:
  - {kind: sine, amplitude: [0.5, 0.5], omega: [0.5, 0.7], until: 40}
  - {kind: constant, value: [2, 2], start: 40}
faults:
  - {kind: robot_lost, robots: [3], start: 30}
