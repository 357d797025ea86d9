# nsb-mujoco tune's short version of heavy_robot_2d (the tune suite): 30 s, the sine disturbance until 15 s and the constant
# 2 N one after, so that a trial sees both phases of the 80 s case (its final window lies in the constant phase).
# Four robots of different masses (1, 2, 0.5 and 3 kg; the laws are tuned for 1 kg) start at the corners
# of a 20 m square, with an obstacle on robot 0's way in to the ring.
name: tune_heavy_robot_2d
description: "4 robots of 1, 2, 0.5 and 3 kg (laws tuned for 1 kg), an obstacle on robot 0's way in"
dim: 2
duration: 30.0
timestep: 0.001
robots:
  initial_positions: [[10, 10], [-10, 10], [-10, -10], [10, -10]]
  mass: [1, 2, 0.5, 3]
  ctrlrange: [-100, 100]
target:
  motion: {start: [3, 0], velocity: [0.1, 0]}
obstacles:
  - motion: {start: [7, 6]}
    radius: 0.5
outer:
  R: 5.0
  d: 2.0
  l: auto              # 2 R sin(pi/4)
  ring_order: auto
  gains: {ring: 2.0, radius: 2.0}
  chi: {mode: adaptive, rho: 0.1}
disturbance:
  - {kind: sine, amplitude: [0.5, 0.5], omega: [0.5, 0.7], until: 15}
  - {kind: constant, value: [2, 2], start: 15}
