# Physical parameters of the feedback controller, feedforward and ripple compensation.
float64 kp       # proportional gain, N/m
float64 fd_hz    # derivative (lead) corner frequency, Hz
float64 fi_hz    # integrator corner frequency, Hz
float64 lp_f_hz  # second-order low-pass corner frequency, Hz
float64 lp_zeta  # second-order low-pass damping ratio, -
Notch[] notches  # notch filters, in series

float64 ff_acc   # feedforward gain on reference acceleration, N s^2/m
float64 ff_vel   # feedforward gain on reference velocity, N s/m
float64 ff_snap  # feedforward gain on reference snap (4th derivative), N s^4/m
float64 ff_jerk  # feedforward gain on reference jerk (3rd derivative), N s^3/m

# Position-dependent force-ripple compensation (ignored unless ripple_enabled).
bool ripple_enabled
float64 ripple_kc
float64 ripple_w0_rad_per_m  # fundamental spatial frequency, rad/m
float64[] ripple_a
float64[] ripple_b
float64 ripple_gamma0
float64 ripple_gamma1
