# Tuned by gantry-tune --law pid --out results/tune/pid --budget 300 --seed 0 --jobs 0 --trials 20 --training-encoder 1e-6 --max-peak 5 --max-tv-drift 0.1 --max-tv-u 300
# best objective 1.3154156827561625e-06 (trial 253 of 300); see tune.md
/**:
  ros__parameters:
    controller:
      law: pid
    pid:
      bandwidth: 43.76547645795602
      derivative_filter: 19.996271990329415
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
