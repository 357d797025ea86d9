# Saturated Case 1 for learning (the residual mode's test case): ctrlrange +-10 N, where IRPD-SMC as printed
# ends tens of metres off; 20 ms control over 1 ms physics, 1,000 steps of 20 s, draws per seed as Escort2D-v1.
name: saturated_2d_v1
description: "Case 1 with ctrlrange +-10 N for learning: 20 ms control, 20 s, starts +-2 m and disturbance x[0.5, 1.5] per seed"
dim: 2
duration: 20.0
timestep: 0.001
control_decimation: 20
robots:
  initial_positions: [[5, 10], [-5, 5], [-5, -5], [5, -10], [5, 0]]
  mass: 1.0
  ctrlrange: [-10, 10]
target:
  motion: {start: [3, 0], velocity: [0.1, 0]}
outer:
  R: 5.0
  d: 2.0
  l: auto
  gains: {ring: 2.0, radius: 2.0}
  chi: {mode: adaptive, rho: 0.1}
disturbance:
  - {kind: sine, amplitude: [0.5, 0.5], omega: [0.5, 0.7], until: 10}
  - {kind: constant, value: [2, 2], start: 10}
randomize:
  jitter: 2.0
  disturbance: [0.5, 1.5]
