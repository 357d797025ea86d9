# Escort3D-v1 (the RL version of paper Case 2): 20 ms control over 1 ms physics, 1,000 steps of 20 s,
# starts and disturbance amplitude drawn per seed, position noise as in Case 2.
name: escort_3d_v1
description: "Case 2 for learning: 20 ms control, 20 s, starts +-2 m and disturbance x[0.5, 1.5] per seed, noise 0.2"
dim: 3
duration: 20.0
timestep: 0.001
control_decimation: 20
robots:
  initial_positions: [[-10, 1, 0], [-1, -10, 0.3], [10, 0, 1], [0, 0.5, 10], [0, 10, 0.3], [0, 0, -10]]
  mass: 1.0
  ctrlrange: [-100, 100]
target:
  motion: {start: [0, 3, 0], velocity: [0.1, 0.1, 0], amplitude: [0, 0, 1], omega: [0, 0, 0.1]}
obstacles:
  - motion: {start: [15, 3, -4.5]}
    radius: 0.5
outer:
  R: 5.0
  d: 2.0
  l: auto              # sqrt(2) R, octahedron
  ring_order: auto
  gains: {ring: 2.0, radius: 2.0}
  chi: {mode: adaptive, rho: 0.1}
disturbance:
  - {kind: sine, amplitude: [0.5, 0.5, 0.5], omega: [0.5, 0.7, 0.5], phase: [0, 0, 1.5707963267948966]}
noise:
  position_std: 0.2
randomize:
  jitter: 2.0
  disturbance: [0.5, 1.5]
