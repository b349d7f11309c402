# Tuned by gantry-tune --law gst --out results/tune/gst --budget 300 --seed 0 --jobs 0 --trials 20 --training-encoder 1e-6 --max-peak 5 --max-tv-drift 0.1 --max-tv-u 300
# best objective 1.4142135623745093e-06 (trial 298 of 300); see tune.md
/**:
  ros__parameters:
    controller:
      law: gst
    gst:
      lam: 169.09739661452727
      k1: 1.8115508468621988
      k2: 10.92322731522314
      kc: 0.005065605851368127
      u_max: 10.0
