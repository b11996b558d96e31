# Paper 2 section IV: linear-motor force ripple (30 mm magnet pitch) and a cable force on the mass-damper stage,
# feedforward already tuned; the ripple compensation
#   F_fr = kc v [sum a_k sin(k w0 r) + b_k cos(k w0 r) + gamma0 + gamma1 r]
# is tuned from zero. kc = b/k = 0.6: at constant velocity the controller output is u = (b/k) v, the paper's
# approximation u(y) ~ kc v(t).
name: mass_damper_ripple
description: Paper 2 force-ripple compensation tuning on the mass-damper stage with ripple and cable force.
ts_s: 1.0e-4
plant: {type: mass_damper, k: 12.0, m: 5.3, b: 7.2}
disturbance: {seed: 11, sensor_noise_rms_m: 1.0e-9}
ripple: {w0_rad_per_m: 209.43951023931953, a: [0.05, 0.02], b: [0.03, -0.01]}
cable: {offset_n: 0.005, slope_n_per_m: 0.02}
interlocks: {following_error_limit_m: 1.0e-2}
controller:
  lowpass: {f_hz: 800.0, zeta: 0.7}
  kp: 8000.0
  fd_hz: 13.0
  fi_hz: 5.0
  ff_acc: 0.44166666666666665   # m/k, tuned
  ff_vel: 0.6                   # b/k, tuned
  ripple_compensation: {kc: 0.6, w0_rad_per_m: 209.43951023931953, a: [0.0, 0.0], b: [0.0, 0.0], gamma0: 0.0, gamma1: 0.0}
trajectory: {type: scan_and_return, scan_velocity_m_s: 0.25, a_max_m_s2: 0.25, j_max_m_s3: 25.0, scan_time_s: 0.3}
tuning:
  mode: ripple
  iterations: 10
  ripple: {gamma: 0.7, window: [scan, return_scan]}
