# Designed on the fixed realistic-tuned PID of pid.yaml (the two-stage design: the feedback
# first, then only the learning): the PD learning filter at the PID's own gains
# (learning_gain 1), a lead of 2 samples and an 8 Hz zero-phase Q. It converges on every
# realistic matrix scenario over 100 trials, the 50 Hz mode included, and beats the PID alone
# by 1.2x to 2.1x there; the inverse filter wins by more but diverges with the 50 Hz mode
# (docs/tuning.md). Checked with:
#   python bench/learning_goal.py --law pid_ilc --gains packaged
/**:
  ros__parameters:
    controller:
      law: pid_ilc
    pid_ilc:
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
      learning_gain: 1.0
      lead: 2
      q_cutoff: 8.0
      learning_filter: pd
