# Designed on the fixed realistic-tuned PID of pid.yaml (the two-stage design: the feedback
# first, then only the learning): NO-ILC on the PID loop with one sample of delay and a 2 kHz
# current loop, linearised along the reference with friction (at rest the friction's slope
# Fc / vs dominates the loop) at half the nominal Fc, the least of the realistic draws, a
# 20 Hz zero-phase Q applied twice (a steep roll-off below a 50 Hz mode) and input_weight 30
# against a slow drift with that mode. Checked against the PID alone on every realistic
# matrix scenario and on 12 held-out realistic draws (docs/tuning.md):
#   python bench/learning_goal.py --law noilc --gains packaged
#   python bench/learning_goal.py --law noilc --gains packaged --draws 12 --seed 11 --trials 50
/**:
  ros__parameters:
    controller:
      law: noilc
    noilc:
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
      input_weight: 30.0
      change_weight: 1000.0
      sync_weight: 0.0
      model_delay: 1
      model_amplifier_bandwidth: 2000.0
      model_coulomb_friction:
      - 2.5
      - 3.0
      - 2.0
      model_friction_velocity: 0.001
      q_cutoff: 20.0
      q_passes: 2
