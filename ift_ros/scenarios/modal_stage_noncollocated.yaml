# A modal stage for autotune: a 12 kg rigid body with light viscous damping, a non-collocated mode at 1180 Hz
# whose resonance comes before its anti-resonance and flips the phase by 180 deg, and a collocated mode above it.
# The start is a safe, low-bandwidth PID (about 100 Hz crossover) with a low-pass and no notches.
name: modal_stage_noncollocated
description: >
  Modal stage, 12 kg rigid body, viscous damping 30 N s/m, modes at 1180 Hz (non-collocated, damping 0.015,
  gain 0.35) and 2350 Hz (collocated, 0.01, 0.2); the 150-300 Hz machine disturbance of the wafer_stage scenario;
  safe start PID 1.4e6 N/m, fd 33 Hz, fi 10 Hz, low-pass 500 Hz, no notches; Sb = 6 dB, epsilon = 0.5 dB.
ts_s: 1.0e-4
plant:
  type: modal
  mass_kg: 12.0
  viscous_n_s_m: 30.0
  modes:
    - {f_hz: 1180.0, damping: 0.015, gain: 0.35, collocated: false}
    - {f_hz: 2350.0, damping: 0.01, gain: 0.2}
disturbance:
  seed: 13
  sensor_noise_rms_m: 0.3e-9
  output:
    - {kind: bandpass, rms_m: 1.5e-9, f_lo_hz: 150.0, f_hi_hz: 300.0, order: 4}
    - {kind: lowpass, rms_m: 1.0e-9, f_hi_hz: 20.0, order: 2}
interlocks:
  following_error_limit_m: 1.0e-3
  force_limit_n: 2.0e4
controller:
  kp: 1.4e6                      # N/m: about 100 Hz crossover on 12 kg
  fd_hz: 33.0
  fi_hz: 10.0
  lowpass: {f_hz: 500.0, zeta: 0.7}
  notches: []
  ff_acc: 11.96                  # kg; 0.3 % below the rigid-body mass
  ff_vel: 30.0                   # N s/m, the viscous damping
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
