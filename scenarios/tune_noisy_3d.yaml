# nsb-mujoco tune's short version of noisy_case2_3d (the tune suite): its first 30 s.
# Paper Case 2 with measurement noise of 0.5 m (the paper's 0.2): adaptive gains that integrate |s| grow.
name: tune_noisy_3d
description: "Case 2 with position noise std 0.5"
dim: 3
duration: 30.0
timestep: 0.001
seed: 0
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
  l: auto
  gains: {ring: 2.0, radius: 2.0}
  chi: {mode: adaptive, rho: 0.1}
disturbance:
  - {kind: sine, amplitude: [0.5, 0.5, 0.5], omega: [0.5, 0.7, 0.5], phase: [0, 0, 1.5707963267948966]}
noise:
  position_std: 0.5
