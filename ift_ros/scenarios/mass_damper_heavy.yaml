# Paper 2's feedforward tuning on another plant: P(s) = 3 / (20 s^2 + 40 s); expected (m/k, b/k) = (6.667, 13.333).
# Same loop shape as mass_damper (kp scaled by m/k).
name: mass_damper_heavy
description: A heavier mass-damper 3/(20 s^2 + 40 s), feedforward tuning from (0, 0).
ts_s: 1.0e-4
plant: {type: mass_damper, k: 3.0, m: 20.0, b: 40.0}
disturbance: {seed: 7, sensor_noise_rms_m: 1.0e-9}
interlocks: {following_error_limit_m: 1.0e-2}
controller: {lowpass: {f_hz: 800.0, zeta: 0.7}, kp: 120000.0, fd_hz: 13.0, fi_hz: 5.0, ff_acc: 0.0, ff_vel: 0.0}
trajectory: {type: scan_and_return, scan_velocity_m_s: 0.1, a_max_m_s2: 0.2, j_max_m_s3: 20.0, scan_time_s: 0.6,
             dwell_time_s: 0.05, lead_time_s: 0.02}
tuning: {mode: feedforward, iterations: 10}
