# nsb-mujoco tune's short version of saturated_case1_2d (the tune suite): 30 s, the sine disturbance until 15 s and the constant
# 2 N one after, so that a trial sees both phases of the 80 s case (its final window lies in the constant phase).
# Case 1 with tight actuators (±10 N): the initial transient commands far more than the
# actuators give, so MuJoCo clips; compare how each controller copes (saturation_fraction,
# torque_peak of the command against tau_applied in trajectory.npz).
name: tune_saturated_2d
description: "Case 1 with ctrlrange ±10 N: actuator saturation"
dim: 2
duration: 30.0
timestep: 0.001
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
  - {kind: sine, amplitude: [0.5, 0.5], omega: [0.5, 0.7], until: 15}
  - {kind: constant, value: [2, 2], start: 15}
