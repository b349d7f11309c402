# Tuned by gantry-tune --law gst --out results/tune-realistic/gst --budget 200 --seed 0 --jobs 0 --trials 20 --training-encoder 1e-6 --training-limits --max-peak 5 --max-tv-drift 0.1 --max-tv-u 300
# best objective 0.00013159682588386094 (trial 169 of 200); see tune.md
/**:
  ros__parameters:
    controller:
      law: gst
    gst:
      lam: 3.268611444263064
      k1: 0.1445831540654152
      k2: 2.7340488696554184
      kc: 9.679562914810235
      u_max: 10.0
