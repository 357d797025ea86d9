# nsb-mujoco tune's short version of mass_uncertain_2d (the tune suite): 30 s, the sine disturbance until 15 s and the constant
# 2 N one after, so that a trial sees both phases of the 80 s case (its final window lies in the constant phase).
# Case 1 with model uncertainty drawn per seed (masses, starts, disturbance amplitude) and an obstacle
# placed on robot 0's way in: run it with --seeds K.
name: tune_mass_uncertain_2d
description: "Case 1, per seed: masses x[0.5, 3], starts +-2 m, disturbance x[0.5, 1.5], an obstacle on robot 0's path"
dim: 2
duration: 30.0
timestep: 0.001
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
  gains: {ring: 2.0, radius: 2.0}
  chi: {mode: adaptive, rho: 0.1}
disturbance:
  - {kind: sine, amplitude: [0.5, 0.5], omega: [0.5, 0.7], until: 15}
  - {kind: constant, value: [2, 2], start: 15}
randomize:
  jitter: 2.0
  mass: [0.5, 3.0]
  disturbance: [0.5, 1.5]
  obstacle: {robot: 0, fraction: 0.5}
