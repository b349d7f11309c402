# Tuned by gantry-tune --law st --out results/tune-realistic/st --budget 200 --seed 0 --jobs 0 --trials 20 --training-encoder 1e-6 --training-limits --max-peak 5 --max-tv-drift 0.1 --max-tv-u 300
# best objective 0.00017032059224122628 (trial 156 of 200); see tune.md
/**:
  ros__parameters:
    controller:
      law: st
    st:
      lam: 6.336487264085031
      k1: 0.25248265878532444
      k2: 9.600476796217718
      u_max: 10.0
