# Round 2 of BENCHMARKS.md "Tuned gains": tuned by nsb-mujoco tune CONTROLLER --suite tune --seeds 4 --trials 60 (the 30 s
# tune_* scenarios). Run with  nsb-mujoco bench --variants scenarios/sets/tuned.yaml --controllers all,irpd_smc_tuned,...
irpd_smc_tuned:
  controller: irpd_smc
  options:
    k: 7.96325
    r: 5.91364
    mu: 3.0477
    sigma: 3.97975
    k_a: 5.6946
    k_b: 18.884
    lam: 0.642903
    kappa: 0.187412
  description: irpd_smc tuned by nsb-mujoco tune (score, trial 59 of 60) on tune_saturated_2d,
    tune_heavy_robot_2d, tune_mass_uncertain_2d, tune_noisy_3d, 4 seeds
rpd_smc_tuned:
  controller: rpd_smc
  options:
    k: 0.310467
    r: 0.419611
    mu: 5.06942
    sigma: 15.7858
    k_p: 0.754586
    k_d: 4.07806
  description: rpd_smc tuned by nsb-mujoco tune (score, trial 54 of 60) on tune_saturated_2d,
    tune_heavy_robot_2d, tune_mass_uncertain_2d, tune_noisy_3d, 4 seeds
pd_smc_tuned:
  controller: pd_smc
  options:
    k: 13.8864
    r: 3.68131
    k_p: 0.938222
    k_d: 2.1231
  description: pd_smc tuned by nsb-mujoco tune (score, trial 59 of 60) on tune_saturated_2d,
    tune_heavy_robot_2d, tune_mass_uncertain_2d, tune_noisy_3d, 4 seeds
apd_smc_tuned:
  controller: apd_smc
  options:
    k: 1.46036
    r: 5.46009
    mu: 0.674192
    rho0: 0.227607
    k_p: 3.33737
    k_d: 2.55226
  description: apd_smc tuned by nsb-mujoco tune (score, trial 41 of 60) on tune_saturated_2d,
    tune_heavy_robot_2d, tune_mass_uncertain_2d, tune_noisy_3d, 4 seeds
asmc_tuned:
  controller: asmc
  options:
    k: 1.69363
    r: 2.88029
    mu: 2.3157
    rho0: 0.767918
  description: asmc tuned by nsb-mujoco tune (score, trial 57 of 60) on tune_saturated_2d,
    tune_heavy_robot_2d, tune_mass_uncertain_2d, tune_noisy_3d, 4 seeds
