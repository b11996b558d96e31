# The filter-tuning case: paper 1's experimental controller C_PID x C_LP x N1..N5 (Table 1) on an eq. (27)
# stage whose resonance sits at 960 Hz, 12.7 % below the 1100 Hz zero of N1, the notch meant for it (the
# 4th-order model of paper 1 resonates at 1050 Hz). The off-target resonance raises |S| near 860 Hz, so the bound
# limits the PID gains; tuning N1's frequencies beside kp, fd, fi lets the notch move onto the resonance.
name: wafer_stage_detuned_notch
description: >
  Eq. (27) wafer stage with its resonance at 960 Hz (omega_n 6031.9 rad/s, damping 0.009, beta 5.26e9 for the
  same 18.565 kg rigid-body mass as the wafer_stage scenario), 12.7 %
  below N1's 1100 Hz, under paper 1's experimental controller PID x LP x N1..N5; the 150-300 Hz machine
  disturbance of the wafer_stage scenario; constrained feedback IFT (Sb 9.5 dB, epsilon 0.5 dB) of kp, fd, fi and
  N1's zero and pole frequencies.
ts_s: 1.0e-4
plant:
  type: wafer_stage_eq27
  beta: 5.260089536690416e9     # keeps the rigid-body mass beta (2 - 2 cos(wn T)) T^2 at wafer_stage's 18.565 kg
  omega_n_rad_s: 6031.857894892402   # 2 pi 960 Hz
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
  preset: paper1_experiment      # Table 1's LP and N1..N5
  notch_gain: literal            # eq. (30) as printed: gain wp/wz (DC gain wz/wp); `squared`: (wp/wz)^2
  kp: 3.0e6                      # N/m; rho0 as in wafer_stage_experimental
  fd_hz: 50.0
  fi_hz: 10.0
  ff_acc: 18.5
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
    parameters: [kp, fd_hz, fi_hz, notch1.fz_hz, notch1.fp_hz]
    notch_frequencies: true        # N1's frequencies tuned on the linear route, knowingly (autotune keeps a notch a notch)
