# Eight robots in space on a cube's Hamiltonian ring: robots start near the vertices of a cube
# of circumradius 8 m around the target's start, listed in Gray-code order so that consecutive
# robots share a cube edge; the ring spacing is the edge of the cube inscribed in radius R.
name: cube_8_3d
description: "8 robots in 3D on a cube's Hamiltonian ring, l = 2R/sqrt(3)"
dim: 3
duration: 80.0
timestep: 0.001
seed: 0
robots:
  initial_positions: [[-4.6, -1.6, -4.6], [-4.4, -1.7, 4.7], [-4.7, 7.6, 4.5], [-4.5, 7.7, -4.7],
                      [4.6, 7.5, -4.4], [4.7, 7.6, 4.6], [4.5, -1.5, 4.4], [4.6, -1.7, -4.5]]
  mass: 1.0
  ctrlrange: [-100, 100]
target:
  motion: {start: [0, 3, 0], velocity: [0.1, 0.1, 0], amplitude: [0, 0, 1], omega: [0, 0, 0.1]}
outer:
  R: 5.0
  d: 2.0
  l: 5.773502691896258   # 2 R / sqrt(3): the edge of a cube of circumradius R
  ring_order: [0, 1, 2, 3, 4, 5, 6, 7]
  gains: {ring: 2.0, radius: 2.0}
  chi: {mode: adaptive, rho: 0.1}
disturbance:
  - {kind: sine, amplitude: [0.5, 0.5, 0.5], omega: [0.5, 0.7, 0.5], phase: [0, 0, 1.5707963267948966]}
noise:
  position_std: 0.2
