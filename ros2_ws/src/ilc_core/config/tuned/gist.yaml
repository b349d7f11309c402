# Tuned by gantry-tune --law gist --out results/tune-realistic/gist --budget 200 --seed 0 --jobs 0 --trials 20 --training-encoder 1e-6 --training-limits --max-peak 5 --max-tv-drift 0.1 --max-tv-u 300 --set learning.start_trial:=3
# best objective 0.00017289781802265537 (trial 117 of 200); see tune.md
/**:
  ros__parameters:
    controller:
      law: gist
      lam: 12.741378318564253
      k1: 0.021937245568764856
      k2: 6.872517310250195
      kc: 0.03821834863958178
      q: 0.20574420435102916
      beta: 0.1
      epsilon: 0.0006083704260886634
      u_max: 10.0
    learning:
      memory_filter_cutoff: 35.327858994650924
      gain_decay: 0.34272335377106355
      start_trial: 3
