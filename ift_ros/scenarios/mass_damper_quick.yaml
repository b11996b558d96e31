# Paper 2 mass-damper stage (as mass_damper) with a short scan-and-return (about 1 s per experiment): quick runs,
# and the source of the shipped example bag bags/example_feedforward.
name: mass_damper_quick
description: Paper 2 stage with a short (1 s) scan-and-return, for quick runs and the shipped example bag.
ts_s: 1.0e-4
plant: {type: mass_damper, k: 12.0, m: 5.3, b: 7.2}     # force in the actuator's input unit (V)
disturbance: {seed: 7, sensor_noise_rms_m: 1.0e-9}
interlocks: {following_error_limit_m: 1.0e-2}
controller:
  lowpass: {f_hz: 800.0, zeta: 0.7}
  kp: 8000.0          # V/m: crossover 36 Hz, phase margin 65 deg, max|S| 1.08
  fd_hz: 13.0
  fi_hz: 5.0
  ff_acc: 0.0         # rho1, V s^2/m
  ff_vel: 0.0         # rho2, V s/m
trajectory:
  type: scan_and_return
  scan_velocity_m_s: 0.1
  a_max_m_s2: 1.0
  j_max_m_s3: 100.0
  scan_time_s: 0.2
  dwell_time_s: 0.05
  lead_time_s: 0.02
tuning:
  mode: feedforward
  iterations: 10
  feedforward: {gamma: 1.0}
