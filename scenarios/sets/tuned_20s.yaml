# Round 1 of BENCHMARKS.md "Tuned gains": tuned by nsb-mujoco tune CONTROLLER --suite tune --duration 20 --seeds 4
# --trials 100 on the 80/200 s stress cases cut to 20 s. Over-fitted: on the full stress suite IRPD-SMC and APD-SMC
# tuned fail every 2D case (the constant disturbance from 40 s), RPD-SMC tuned every 3D case; kept to reproduce it.
# Run with  nsb-mujoco bench --variants scenarios/sets/tuned_20s.yaml --controllers all,irpd_smc_tuned,...
irpd_smc_tuned:
  controller: irpd_smc
  options:
    k: 5.46905
    r: 3.00262
    mu: 5.30436
    sigma: 3.03121
    k_a: 7.72586
    k_b: 33.9611
    lam: 0.678225
    kappa: 0.0571176
  description: irpd_smc tuned by nsb-mujoco tune (score, trial 93 of 100) on saturated_case1_2d,
    heavy_robot_2d, mass_uncertain_2d, noisy_case2_3d, 4 seeds
rpd_smc_tuned:
  controller: rpd_smc
  options:
    k: 0.255129
    r: 0.533013
    mu: 2.5427
    sigma: 17.9528
    k_p: 0.576862
    k_d: 2.6282
  description: rpd_smc tuned by nsb-mujoco tune (score, trial 94 of 100) on saturated_case1_2d,
    heavy_robot_2d, mass_uncertain_2d, noisy_case2_3d, 4 seeds
pd_smc_tuned:
  controller: pd_smc
  options:
    k: 16.7692
    r: 1.55575
    k_p: 4.47077
    k_d: 0.908339
  description: pd_smc tuned by nsb-mujoco tune (score, trial 97 of 100) on saturated_case1_2d,
    heavy_robot_2d, mass_uncertain_2d, noisy_case2_3d, 4 seeds
apd_smc_tuned:
  controller: apd_smc
  options:
    k: 8.20881
    r: 1.3839
    mu: 0.708694
    rho0: 0.0295887
    k_p: 5.3891
    k_d: 1.26905
  description: apd_smc tuned by nsb-mujoco tune (score, trial 99 of 100) on saturated_case1_2d,
    heavy_robot_2d, mass_uncertain_2d, noisy_case2_3d, 4 seeds
asmc_tuned:
  controller: asmc
  options:
    k: 2.58166
    r: 2.3175
    mu: 1.54195
    rho0: 0.644171
  description: asmc tuned by nsb-mujoco tune (score, trial 69 of 100) on saturated_case1_2d,
    heavy_robot_2d, mass_uncertain_2d, noisy_case2_3d, 4 seeds
