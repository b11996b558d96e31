# One experiment's sampled signals; all arrays have the same length.
builtin_interfaces/Time stamp
uint64 experiment_id
string kind               # experiment kind, e.g. "nominal"
float64 ts_s              # sample time, s
float64[] t_s             # time, s
float64[] r_m             # reference position, m
float64[] y_m             # measured position, m
float64[] e_m             # tracking error r - y, m
float64[] u_aux_m         # auxiliary reference injection, m
float64[] u_fb_n          # feedback controller force, N
float64[] u_ff_n          # feedforward force, N
float64[] force_n         # total force applied to the plant, N
float64[] v_m             # output disturbance, m (emulator truth)
float64[] noise_m         # sensor noise, m (emulator truth)
uint64 controller_version # ControllerRealisation.version in the loop
string status             # "ok" or "aborted"
string message
