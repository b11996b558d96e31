# Paper 2 (iterative feedforward tuning): the mass-damper stage P(s) = 12 / (5.3 s^2 + 7.2 s), ZOH at 10 kHz,
# under PID feedback, scan-and-return reference; the feedforward F(s) = rho1 s^2 + rho2 s starts at (0, 0) and
# should converge to (m/k, b/k) = (0.4417, 0.6000).
name: mass_damper
description: Paper 2 simulation stage 12/(5.3 s^2 + 7.2 s), PID feedback (crossover 36 Hz), feedforward tuning.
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
  a_max_m_s2: 0.2
  j_max_m_s3: 20.0
  scan_time_s: 0.6
  dwell_time_s: 0.05
  lead_time_s: 0.02
tuning:
  mode: feedforward
  iterations: 10
  feedforward: {gamma: 1.0}
