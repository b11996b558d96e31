# Paper 2's feedforward and paper 1's constrained feedback IFT in one campaign (mode feedforward+feedback) on
# paper 1's eq. (27) wafer stage: the `wafer_stage` scenario with no feedforward at the start.
name: wafer_stage_ff_fb
description: >
  Paper 1 eq. (27) wafer stage (beta 4.42e9, omega_n 6.6e3 rad/s, damping 0.009) at 10 kHz, PID x LP x N1 from
  paper 1's rho0 and no feedforward; one campaign tunes the feedforward F = rho1 s^2 + rho2 s (paper 2, 3
  iterations), then the feedback (paper 1, constrained: Sb = 9.5 dB, epsilon = 0.5 dB; 10 iterations), then the
  feedforward again (2 iterations).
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
  preset: paper1_simulation
  kp: 8.0e6                      # N/m
  fd_hz: 80.0
  fi_hz: 20.0
  ff_acc: 0.0                    # kg: no feedforward at the start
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
  mode: feedforward+feedback
  iterations: 10                 # of the feedback part
  feedforward_before: 3
  feedforward_after: 2
  feedback:
    sb_db: 9.5
    epsilon_db: 0.5
    alpha_m2: 1.0e-17
    gamma0: 1.0
    constrained: true
    window: [acceleration, scan]
