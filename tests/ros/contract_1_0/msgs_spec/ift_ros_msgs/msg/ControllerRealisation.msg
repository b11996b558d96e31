# Discrete-time realisation of a controller, as applied in the loop.
builtin_interfaces/Time stamp
float64 ts_s               # sample time, s
string discretisation      # e.g. "tustin, notches prewarped at fz"
uint32 n_sections          # number of second-order sections
float64[] sos              # row-major n_sections x 6, rows [b0 b1 b2 1 a1 a2]
ControllerParams params    # the physical parameters it realises
uint64 version             # increases with every controller update
