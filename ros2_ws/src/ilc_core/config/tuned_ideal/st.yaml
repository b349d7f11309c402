# Tuned by gantry-tune --law st --out results/tune/st --budget 300 --seed 0 --jobs 0 --trials 20 --training-encoder 1e-6 --max-peak 5 --max-tv-drift 0.1 --max-tv-u 300
# best objective 1.4142135623745093e-06 (trial 213 of 300); see tune.md
/**:
  ros__parameters:
    controller:
      law: st
    st:
      lam: 199.8125878281814
      k1: 1.9885547353296147
      k2: 9.302997194453596
      u_max: 10.0
