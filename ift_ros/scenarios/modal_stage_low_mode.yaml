# A modal stage for autotune: a 20 kg rigid body with a collocated mode below 1 kHz, a second collocated mode
# and a non-collocated one, none of which any shipped controller anticipates. The start is a safe,
# low-bandwidth PID (about 60 Hz crossover, a tenth of the first mode) with a low-pass and no notches.
name: modal_stage_low_mode
description: >
  Modal stage, 20 kg rigid body, modes at 640 Hz (collocated, damping 0.02, gain 0.5), 1530 Hz (collocated,
  0.012, 0.3) and 2750 Hz (non-collocated, 0.01, 0.15), one sample of delay; the 150-300 Hz machine
  disturbance of the wafer_stage scenario; safe start PID 9e5 N/m, fd 20 Hz, fi 6 Hz, low-pass 300 Hz, no notches;
  Sb = 6 dB, epsilon = 0.5 dB.
ts_s: 1.0e-4
plant:
  type: modal
  mass_kg: 20.0
  delay_s: 1.0e-4
  modes:
    - {f_hz: 640.0, damping: 0.02, gain: 0.5}
    - {f_hz: 1530.0, damping: 0.012, gain: 0.3}
    - {f_hz: 2750.0, damping: 0.01, gain: 0.15, collocated: false}
disturbance:
  seed: 11
  sensor_noise_rms_m: 0.3e-9
  output:
    - {kind: bandpass, rms_m: 1.5e-9, f_lo_hz: 150.0, f_hi_hz: 300.0, order: 4}
    - {kind: lowpass, rms_m: 1.0e-9, f_hi_hz: 20.0, order: 2}
interlocks:
  following_error_limit_m: 1.0e-3
  force_limit_n: 2.0e4
controller:
  kp: 9.0e5                      # N/m: about 60 Hz crossover on 20 kg
  fd_hz: 20.0
  fi_hz: 6.0
  lowpass: {f_hz: 300.0, zeta: 0.7}
  notches: []
  ff_acc: 19.94                  # kg; 0.3 % below the rigid-body mass
  ff_vel: 0.0
trajectory:
  type: point_to_point
  scan_velocity_m_s: 0.25
  a_max_m_s2: 5.0
  j_max_m_s3: 1000.0
  s_max_m_s4: 2.0e+5               # snap-limited (jerk ramps over 5 ms): autotune tunes ff_snap on it
  scan_time_s: 0.4
  lead_time_s: 0.005
  settle_time_s: 0.01
frf:
  duration_s: 20.0
  amplitude_m: 1.0e-6
  f_max_hz: 4500.0
  resolution_hz: 2.0
tuning:
  mode: autotune                 # FRF, notches and low-pass placed, then a trust-region IFT
  iterations: 12                 # of the refinement
  placement:
    margin_db: 0.5               # |S| <= S_b - 0.5 dB on the measured FRF for every applied controller
  feedback:
    sb_db: 6.0
    epsilon_db: 0.5
    alpha_m2: 1.0e-17
    gamma0: 1.0
    constrained: true
    window: [acceleration, scan]
