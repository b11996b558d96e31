# Lockstep mode: the controller's answer to LoopSample index.
uint64 experiment_id
uint64 index
float64 u_fb_n   # feedback force, N
