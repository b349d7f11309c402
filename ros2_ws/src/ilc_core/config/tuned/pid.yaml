# Tuned by gantry-tune --law pid --out results/tune-realistic/pid --budget 200 --seed 0 --jobs 0 --trials 20 --training-encoder 1e-6 --training-limits --max-peak 5 --max-tv-drift 0.1 --max-tv-u 300
# best objective 6.71716734534348e-05 (trial 171 of 200); see tune.md
/**:
  ros__parameters:
    controller:
      law: pid
    pid:
      bandwidth: 7.803908712686429
      derivative_filter: 2.015447081488057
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
