# Surviving mutants of scripts/mutation.py's module rigid_body that no test can tell apart from the code, each with why.
# An entry names the function and the mutated line(s) as mutmut writes them (the diff's + lines, stripped, joined by
# " / "). An entry that matches no surviving mutant is stale, and the script says so.

- function: RigidBody.magnitude
  mutated: 'w = 2.0 * np.pi * np.asarray(f_hz, dtype=None)'
  why: frequencies are floats by the contract (an FRF's f_hz), and an integer array times 2.0 pi is the same float64 array, so the dtype changes nothing
- function: RigidBody.magnitude
  mutated: 'w = 2.0 * np.pi * np.asarray(f_hz, )'
  why: frequencies are floats by the contract (an FRF's f_hz), and an integer array times 2.0 pi is the same float64 array, so the dtype changes nothing
- function: fit_rigid_body
  mutated: 'rb = RigidBody(m_kg, f0, hi, None)'
  why: the line's RMS is a placeholder while the band grows (magnitude() does not read it) and is replaced by the band's RMS before the line is returned
- function: fit_rigid_body
  mutated: 'rb = RigidBody(m_kg, f0, hi, 1.0)'
  why: the line's RMS is a placeholder while the band grows (magnitude() does not read it) and is replaced by the band's RMS before the line is returned
