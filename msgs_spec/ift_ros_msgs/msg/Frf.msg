# A measured frequency response function.
builtin_interfaces/Time stamp
uint64 experiment_id
string method          # estimation method
string quantity        # e.g. "plant m/N"
float64[] f_hz         # frequency, Hz
float64[] re           # real part, in the unit of quantity
float64[] im           # imaginary part, in the unit of quantity
float64[] coherence    # magnitude-squared coherence, 0..1
