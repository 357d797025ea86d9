# Escort2D-v1 (the RL version of paper Case 1): 20 ms control over 1 ms physics, 1,000 steps of 20 s,
# starts and disturbance amplitude drawn per seed. The classical layers reach the ring within it.
name: escort_2d_v1
description: "Case 1 for learning: 20 ms control, 20 s, starts +-2 m and disturbance x[0.5, 1.5] per seed"
dim: 2
duration: 20.0
timestep: 0.001
control_decimation: 20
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
  - {kind: sine, amplitude: [0.5, 0.5], omega: [0.5, 0.7], until: 10}
  - {kind: constant, value: [2, 2], start: 10}
randomize:
  jitter: 2.0
  disturbance: [0.5, 1.5]
