# Tuned by gantry-tune --law pid_ilc --out results/tune/pid_ilc --budget 300 --seed 0 --jobs 0 --trials 20 --training-encoder 1e-6 --max-peak 5 --max-tv-drift 0.1 --max-tv-u 300
# best objective 1.4142135623745093e-06 (trial 31 of 300); see tune.md
/**:
  ros__parameters:
    controller:
      law: pid_ilc
    pid_ilc:
      bandwidth: 39.70997287581958
      derivative_filter: 5.932247812181867
      u_max: 10.0
      lam: 5.0
      model_mass:
      - 9.669500000000001
      - 9.5275
      - 11.512
      model_damping:
      - 172.7
      - 172.7
      - 172.7
      model_k_f: 100.0
      learning_gain: 0.10811477830906388
      lead: 1
      q_cutoff: 31.070575893949094
