# Paper Case 1: five robots in the plane surround a target moving at 0.1 m/s.
name: paper_case1_2d
description: "Gao et al. Case 1: 2D, 5 robots, sine then constant 2 N disturbance, no obstacle, no noise"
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
  l: auto              # 2 R sin(pi/5)
  ring_order: auto
  gains: {ring: 2.0, radius: 2.0}
  chi: {mode: adaptive, rho: 0.1}
disturbance:
  - {kind: sine, amplitude: [0.5, 0.5], omega: [0.5, 0.7], until: 40}
  - {kind: constant, value: [2, 2], start: 40}
