# The shipped variants: each cures one failure of a printed law (docs/math.md, "Adaptation options"
# and "Options beyond the paper"). Run them by name: nsb-mujoco bench --controllers irpd_smc,irpd_smc_aw
irpd_smc_aw:
  controller: irpd_smc
  options: {anti_windup: conditional}
  description: IRPD-SMC, no weight update on a clipped axis (saturation)
rpd_smc_aw:
  controller: rpd_smc
  options: {anti_windup: conditional}
  description: RPD-SMC, no weight update on a clipped axis (saturation)
irpd_smc_rel:
  controller: irpd_smc
  options: {rbf_input: relative}
  description: IRPD-SMC, the network's reference input relative to the target (far from the origin)
irpd_smc_cured:
  controller: irpd_smc
  options: {anti_windup: conditional, rbf_input: relative}
  description: IRPD-SMC with both network cures (saturation, distance from the origin)
apd_smc_leak:
  controller: apd_smc
  options: {leakage: 0.1}
  description: APD-SMC, sigma-modification 0.1 of its adaptive gain (noise)
asmc_leak:
  controller: asmc
  options: {leakage: 0.1}
  description: ASMC, sigma-modification 0.1 of its adaptive gain (noise)
irpd_smc_formation:
  controller: irpd_smc
  outer: {centroid_task: {gain: 2.0}, robot_avoidance: {distance: 1.0}}
  description: IRPD-SMC with the centroid task and inter-robot avoidance at 1 m (the formation's shape)
