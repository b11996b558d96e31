# Paper 1's experimental controller: C_PID x C_LP x N1..N5 (Table 1) on the eq. (27) model.
# Used by the simulator benchmark (the 20 M samples/s figure) and as a starting point for a 5-notch machine.
name: wafer_stage_experimental
description: Paper 1 eq. (27) wafer stage under the experimental controller PID x LP x N1..N5, with force ripple.
ts_s: 1.0e-4
plant: {type: wafer_stage_eq27, beta: 4.42e9, omega_n_rad_s: 6600.0, damping: 0.009}
disturbance:
  seed: 11
  sensor_noise_rms_m: 0.3e-9
  output:
    - {kind: bandpass, rms_m: 1.5e-9, f_lo_hz: 150.0, f_hi_hz: 300.0}
ripple: {w0_rad_per_m: 196.35, a: [0.01, 0.003], b: [0.005, 0.001]}   # 32 mm magnet pitch
cable: {offset_n: 0.5, slope_n_per_m: -2.0}
interlocks: {following_error_limit_m: 1.0e-3, force_limit_n: 2.0e4}
controller: {preset: paper1_experiment, kp: 3.0e6, fd_hz: 50.0, fi_hz: 10.0, ff_acc: 18.5}
trajectory: {type: point_to_point, scan_velocity_m_s: 0.25, a_max_m_s2: 5.0, j_max_m_s3: 1000.0, scan_time_s: 0.4,
             lead_time_s: 0.005, settle_time_s: 0.01}
tuning: {mode: feedback, iterations: 10}
