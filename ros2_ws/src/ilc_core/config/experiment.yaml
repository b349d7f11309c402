# The experiment scenario: the single source for the offline runner and every node.
# /** holds what several nodes share; then one block per node. Units are SI (A for
# currents). Pass it to any node with --ros-args --params-file <this file>.
/**:
  ros__parameters:
    sample_time: 0.001              # Ts, s (a whole number of nanoseconds)
    samples_per_trial: 1500         # N: k = 0..N-1, a 1.5 s trial
    timing:                         # how the plant paces a trial
      mode: lockstep                # or 'wall': a sample every Ts on the monotonic clock
      max_overrun_fraction: 0.02    # wall: an axis missing more deadlines reruns the attempt
      allow_short_trial: false      # true: N Ts may end before the move and its settle
      realtime: false               # wall: loop threads ask for SCHED_FIFO, CPUs, 1 us slack
      realtime_priority: 50         # their SCHED_FIFO priority (ros2_control's default)
      realtime_cpus: all            # or a CPU list as a string, e.g. '1' or '0-1'
    reference:                      # r(t) = D (10 tau^3 - 15 tau^4 + 6 tau^5)
      distance: 0.1                 # D, m
      move_time: 1.0                # T_move, s
    plant:                          # Table I of the paper, plus what it leaves open
      m_e: 11.512                   # kg
      m_c: 4.371                    # kg
      m_1: 1.728                    # kg
      m_2: 1.586                    # kg
      k_v: 8693.7                   # N/m
      gamma_1: 172.7                # N*s/m
      gamma_2: 172.7                # N*s/m
      gamma_e: 172.7                # N*s/m
      k_f: 100.0                    # N/A
      cross_arm_length: 0.6         # L, m (assumed)
      flexure_sign: restoring       # or 'literal' (the paper's printed sign, unstable)
      coulomb_friction: [5.0, 6.0, 4.0]     # Fc of X1, X2, Y, N
      friction_velocity: 0.001      # vs, m/s
      cogging_amplitude: [2.0, 2.0, 1.5]    # A of X1, X2, Y, N
      cogging_period: 0.02          # p, m
      substeps: 10                  # RK4 steps per sample period
      random_force_std: 0.0         # N; > 0 adds a seeded non-repeating force
      random_seed: 0
      travel_limit: 0.2             # m; a carriage beyond it trips the trial (zero force)
      current_limit: 10.0           # A; a command beyond it trips the trial (zero force)
      encoder_resolution: 0.0       # m; > 0 quantises the measured positions
      # Limits of a real stage, all off here. Typical values of a linear-motor precision stage:
      command_delay: 0              # samples; 2-3 with the loop closed in the controller over
                                    # EtherCAT, 1 when closed in the drive (CODESYS SoftMotion,
                                    # "Actual values, set values and dead time")
      amplifier_bandwidth: 0.0      # Hz; 0 = ideal current source. Typical 2000: Kollmorgen AKD
                                    # User Guide 8.7.1, default min(2000 Hz, f_PWM / 4); a fast
                                    # current loop about 5000 (TI SPRACO3)
      encoder_noise: 0.0            # m RMS; typical 1.6e-9 with encoder_resolution 2.5e-9:
                                    # Renishaw VIONiC, measured by Dehaeze
                                    # (research.tdehaeze.xyz/test-bench-vionic)
      mode_frequency: [0.0, 0.0, 0.0]       # Hz of X1, X2, Y; 0 = rigid. First modes typically
                                            # 100-1000 Hz (not sourced); needs 2 pi f Ts /
                                            # substeps <= 1 (1591 Hz at 10 substeps)
      mode_damping: [0.0, 0.0, 0.0]         # zeta; typically 0.01-0.05 (not sourced)
      mode_mass_fraction: [0.0, 0.0, 0.0]   # mu in (0, 1) when the mode is on: the measured
                                            # part's share of the axis mass
    controller:                     # the law, and the GIST law's gains: the paper's (Section IV)
      law: gist                     # gist, st, gst, pid, pid_ilc, noilc, or a plugin's law
      lam: 5.0                      # lambda, 1/s
      k1: 0.1
      k2: 0.1
      kc: 0.1
      q: 1.5
      beta: 0.1
      epsilon: 0.001                # hold band on |s|, m/s (not given in the paper)
      u_max: 10.0                   # A
      learning_lead: 0              # samples; > 0 goes beyond the paper (0 = its m_{i+1} = u_ilc)
    st:                             # classic super-twisting (law: st): the paper's gains
      lam: 5.0
      k1: 0.1
      k2: 0.1
      u_max: 10.0
    gst:                            # generalized super-twisting (law: gst): the paper's gains
      lam: 5.0
      k1: 0.1
      k2: 0.1
      kc: 0.1
      u_max: 10.0
    pid:                            # PID by pole placement (law: pid)
      bandwidth: 30.0               # Hz: triple closed-loop pole at -2 pi 30 rad/s
      derivative_filter: 10.0       # tau_d = 1 / (10 * 2 pi bandwidth)
      u_max: 10.0                   # A
      lam: 5.0                      # 1/s, only for the reported s
      # The design model: the nominal plant above. M1 = (me + mc)/2 + m1, M2 likewise, me;
      # written as Python computes them, so the gains are the same floats.
      model_mass: [9.669500000000001, 9.5275, 11.512]   # kg
      model_damping: [172.7, 172.7, 172.7]             # N*s/m
      model_k_f: 100.0              # N/A
    pid_ilc:                        # that PID plus PD-type ILC (law: pid_ilc)
      bandwidth: 30.0
      derivative_filter: 10.0
      u_max: 10.0
      lam: 5.0
      model_mass: [9.669500000000001, 9.5275, 11.512]
      model_damping: [172.7, 172.7, 172.7]
      model_k_f: 100.0
      learning_gain: 1.0            # lp = kp, ld = kd of the PID (5 diverges in 10 trials)
      lead: 1                       # samples: u(k) first shows in y(k + 1)
      q_cutoff: 40.0                # Hz of the zero-phase Q-filter
      learning_filter: pd           # or 'inverse': the regularised inverse of the loop's PS
      model_delay: 0                # inverse only: samples of command delay in its model
      model_amplifier_bandwidth: 0.0  # inverse only: Hz of the model's current loop; 0 = ideal
      inverse_regularization: 0.1   # inverse only: |PS| inverted well above this x its peak
      inverse_tail: 100             # inverse only: samples at the end that hold the one before
    noilc:                          # that PID plus norm-optimal ILC (law: noilc)
      bandwidth: 30.0               # the PID and its design model, as pid above
      derivative_filter: 10.0
      u_max: 10.0
      lam: 5.0
      model_mass: [9.669500000000001, 9.5275, 11.512]
      model_damping: [172.7, 172.7, 172.7]
      model_k_f: 100.0
      # J = ||e/1um||^2 + sync_weight ||(e1 - e2)/1um||^2 + input_weight ||u/1A||^2
      #     + change_weight ||(u_{j+1} - u_j)/1A||^2, on the lifted design model
      input_weight: 0.0             # 0 = learn to zero error on the model
      change_weight: 1.0            # slows learning where the model gain is small
      sync_weight: 0.0              # 0 = X1 and X2 learn independently
      model_delay: 0                # samples of command delay in the model (30 Hz PID: <= 1)
      model_amplifier_bandwidth: 0.0  # Hz of the model's current loop; 0 = ideal current source
      model_coulomb_friction: [0.0, 0.0, 0.0]  # N; > 0: the model linearised along r'
      model_friction_velocity: 0.001  # m/s, vs of the model's friction Fc tanh(v / vs)
      model_mode_frequency: [0.0, 0.0, 0.0]  # Hz of a structural mode per axis; 0 = rigid
      model_mode_damping: [0.02, 0.02, 0.02]  # damping ratio of each mode
      model_mode_mass_fraction: [0.2, 0.2, 0.2]  # of the axis's mass, beyond its mode
      q_cutoff: 0.0                 # Hz of the zero-phase Q on the memory; 0 = Q is 1
      q_passes: 1                   # times Q is applied (2: a steeper roll-off)
    learning:                       # memory shaping between trials (beyond the paper)
      memory_filter_cutoff: 0.0     # Hz of the zero-phase Q on the memory; 0 = off
      gain_decay: 1.0               # g_i = gain_decay^(i - start_trial + 1); 1 = off
      start_trial: 1                # first trial whose memory update is shaped

# Node options (not part of the scenario). The manager's trials, output_dir and
# bag_storage are set by gantry-experiment; every node also takes `executor`.
gantry_sim:
  ros__parameters:
    watchdog_timeout: 0.5           # s of wall clock without a command -> abort the trial
gist_controller_x1:
  ros__parameters:
    axis: 'x1'
gist_controller_x2:
  ros__parameters:
    axis: 'x2'
gist_controller_y:
  ros__parameters:
    axis: 'y'                       # quoted: YAML reads a bare y as true
ilc_manager:
  ros__parameters:
    startup_timeout: 30.0           # s to wait for the other nodes
    service_timeout: 10.0           # s per reset/start exchange
    trial_timeout: 120.0            # s per trial (wall clock)
