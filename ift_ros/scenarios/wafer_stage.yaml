# Paper 1 (constrained IFT): the 4th-order wafer-stage model of eq. (27) under C_PID x C_LP x N1 (Table 1),
# with a machine-specific disturbance in 150-300 Hz like the one the paper's IFT discovered.
name: wafer_stage
description: >
  Paper 1 eq. (27) wafer stage (beta 4.42e9, omega_n 6.6e3 rad/s, the fitted damping 0.009) at 10 kHz,
  PID x LP x N1, point-to-point move with a constant-velocity scan, constrained feedback IFT with
  Sb = 9.5 dB, epsilon = 0.5 dB, alpha = 10 nm^2, gamma0 = 1.
ts_s: 1.0e-4
plant:
  type: wafer_stage_eq27
  beta: 4.42e9
  omega_n_rad_s: 6600.0
  damping: 0.009
disturbance:
  seed: 7
  sensor_noise_rms_m: 0.3e-9
  output:
    - {kind: bandpass, rms_m: 1.5e-9, f_lo_hz: 150.0, f_hi_hz: 300.0, order: 4}
    - {kind: lowpass, rms_m: 1.0e-9, f_hi_hz: 20.0, order: 2}
interlocks:
  following_error_limit_m: 1.0e-3
  force_limit_n: 2.0e4
controller:
  preset: paper1_simulation      # Table 1's LP (1400 Hz, 0.8) and N1 (1100/0.12, 900/0.20)
  # rho0: a manual loop-shaping default, well inside the bound (see docs/results.md for its |S|).
  kp: 8.0e6                      # N/m
  fd_hz: 80.0
  fi_hz: 20.0
  ff_acc: 18.5                   # kg; the true rigid-body mass of eq. (27) is 18.56 kg: a 0.3% mismatch
  ff_vel: 0.0
trajectory:
  type: point_to_point
  scan_velocity_m_s: 0.25
  a_max_m_s2: 5.0
  j_max_m_s3: 1000.0
  scan_time_s: 0.4
  lead_time_s: 0.005
  settle_time_s: 0.01
frf:
  duration_s: 20.0
  amplitude_m: 1.0e-6
  f_max_hz: 4500.0
  resolution_hz: 2.0
tuning:
  mode: feedback
  iterations: 10
  feedback:
    sb_db: 9.5
    epsilon_db: 0.5
    alpha_m2: 1.0e-17
    gamma0: 1.0
    constrained: true
    window: [acceleration, scan]
