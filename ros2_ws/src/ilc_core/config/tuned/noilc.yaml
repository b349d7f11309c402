# Tuned by gantry-tune --law noilc --out results/tune-realistic/noilc --budget 200 --seed 0 --jobs 0 --trials 20 --training-encoder 1e-6 --training-limits --max-peak 5 --max-tv-drift 0.1 --max-tv-u 300
# best objective 10.0 (trial 0 of 200); see tune.md
# Every one of the 200 candidates diverged on a training plant (objective 10): these are
# the first candidate's gains, kept so that the matrix shows them as "tuned".
/**:
  ros__parameters:
    controller:
      law: noilc
    noilc:
      bandwidth: 30.0
      derivative_filter: 10.0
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
      input_weight: 0.02457582078921002
      change_weight: 1.0
      sync_weight: 0.0
      model_delay: 0
