# One notch filter section: zeros at fz_hz (damping zeta_z), poles at fp_hz (damping zeta_p).
float64 fz_hz   # zero frequency, Hz
float64 zeta_z  # zero damping ratio, -
float64 fp_hz   # pole frequency, Hz
float64 zeta_p  # pole damping ratio, -
