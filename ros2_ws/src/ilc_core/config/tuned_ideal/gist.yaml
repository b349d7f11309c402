# Tuned by gantry-tune --law gist --out results/tune/gist --budget 300 --seed 0 --jobs 0 --trials 20 --training-encoder 1e-6 --max-peak 5 --max-tv-drift 0.1 --max-tv-u 300 --set learning.start_trial:=3
# best objective 1.7677669529681367e-06 (trial 242 of 300); see tune.md
/**:
  ros__parameters:
    controller:
      law: gist
      lam: 110.05611215680187
      k1: 1.0731866024076142
      k2: 6.084633673713109
      kc: 9.907911099505359
      q: 0.038423758507979903
      beta: 0.1
      epsilon: 4.571179782448751e-06
      u_max: 10.0
    learning:
      memory_filter_cutoff: 1.353353097345123
      gain_decay: 0.9910513851073233
      start_trial: 3
