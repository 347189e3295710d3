# The paper's setup (Solbeck & Ray 2004, Sec. III): 3 DOF, 1 kg masses,
# 10 N/m springs, first mass grounded, 5 Hz, 0.5 % noise, 20 trials of
# 10,000 samples, 1 % damage on spring 3, Kbar = 5 % of K.
structure:
  dofs: 3
  mass: 1.0
  stiffness: 10.0
  damping_alpha: 0.0
  damping_beta: 0.05
  stiffness_std: 0.1
  scatter: per_trial          # per_trial | fixed
sensors:
  rate_hz: 5.0
  process_noise: 0.005        # fraction of the excitation RMS
  measurement_noise: 0.005    # fraction of the signal RMS
  noise_reference: open_loop_signal   # open_loop_signal (sensor noise floor) | loop_signal
trial:
  samples: 10000
  trials: 20
  seed: 2004
  excitation_std: 1.0         # N, white, on every actuator
damage:
  spring: 3                   # 1-based; spring 1 is grounded
  fraction: 0.01
control:
  target_stiffness_fraction: 0.05
  cases: [open_loop, full_state, position]
  force_limit: null           # N; null for no saturation
identification:
  observer_order: 10
  hankel_rows: 60
  hankel_cols: 60
  validation_orders: [12, 16]
  era_method: minimal         # minimal (validated by both orders) | extracted (paper's literal step)
  eigenvalue_tolerance: 0.05
  mac_threshold: 0.9
  residue_tolerance: 0.2
  cbsi: general               # general (any damping) | normal_mode (classical, proportional damping)
