# The learned policies' leaderboard (BENCHMARKS.md, "Learning the follow task"): the follow task's episodes,
# where a saved policy (policy:PATH) ranks beside the classical controllers on the bench's own metrics.
#   nsb-mujoco bench --suites benchmarks/learned_suite.yaml --suite learned --seeds 20 --first-seed 1000 \
#       --controllers irpd_smc,pd_smc,policy:rl_runs/follow/ppo_follow_seed0,...
learned:
  description: the 20 s learning episodes of Case 1 (20 ms control, starts and disturbance drawn per seed)
  scenarios: [escort_2d_v1]
