# Lockstep mode: one loop sample from the plant emulator to the controller.
uint64 experiment_id
uint64 index
float64 e_m   # tracking error, m
float64 r_m   # reference position, m
