# The shipped suites: named sets of shipped scenarios, run by `nsb-mujoco bench --suite NAME`
# (the default bench runs `paper`). A suite bench ends with a leaderboard (docs/metrics.md).
paper:
  description: the paper's two cases and their obstacle-on-path variants, so that avoidance is exercised
  scenarios: [paper_case1_2d, paper_case2_3d, obstacle_path_2d, obstacle_path_3d]
  # the five printed laws, and the shipped variant that cures Case 2's collision (centroid task + robot avoidance)
  controllers: [all, irpd_smc_formation]
stress:
  description: where the printed laws fail - saturation, heavy robots, uncertain masses, obstacles, many robots, noise, faults
  scenarios: [saturated_case1_2d, saturated_near_bound_2d, heavy_robot_2d, heavy_all_2d, mass_uncertain_2d,
              obstacle_path_2d, obstacle_path_3d, crossing_obstacle_3d, cube_8_3d, noisy_case2_3d,
              actuator_failure_2d, robot_lost_2d]
tune:
  description: "nsb-mujoco tune's cases, 30 s versions: saturation, a heavy robot, uncertain masses, noise"
  scenarios: [tune_saturated_2d, tune_heavy_robot_2d, tune_mass_uncertain_2d, tune_noisy_3d]
