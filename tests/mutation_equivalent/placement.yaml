# Surviving mutants of scripts/mutation.py's module placement that no test can tell apart from the code, each with why.
# An entry names the function and the mutated line(s) as mutmut writes them (the diff's + lines, stripped, joined by
# " / "). An entry that matches no surviving mutant is stale, and the script says so.

- function: design_loop
  mutated: "if float(np.max(s_db_all(params) - limit_all)) >= 0.0:"
  why: differs only when the largest |S| - (S_b - margin) of a loop is exactly 0.0 in floating point, a coincidence no FRF within the contract is built to hit
- function: _crossover_scan
  mutated: "elif best is not None and fc >= 1.5 * fd_hz(best) * 3.0:"
  why: differs only when a geomspace grid crossover equals 1.5 * 3 * (fc_best / 3) exactly in floating point; the grid ratio is 200**(1/59), never a factor of exactly 1.5
- function: design_loop
  mutated: "if q is not None and passes(q) and objective(np.log([q.kp, q.fd_hz, q.fi_hz, q.lowpass.f_hz])) <= objective(x0):"
  why: differs only when a step's objective equals the family point's exactly, i.e. the step is (to the last ulp) the family point itself, and then either choice is the same loop up to exp(log()) rounding
- function: design_loop
  mutated: "below = np.nonzero(loop <= 1.0)[0]"
  why: differs only when |C P| at an FRF point is exactly 1.0 in floating point, a coincidence of the measured data

# readings
- function: estimate_std_db
  mutated: 'c = np.clip(np.asarray(coherence, dtype=float), 1e-6, None)'
  why: a coherence above 1 gives max(1 - c, 0) = 0 over a positive finite sqrt(2 n c), so the std is 0 clipped at 1 or not
- function: estimate_std_db
  mutated: 'c = np.clip(np.asarray(coherence, dtype=float), 1e-6, 2.0)'
  why: a coherence above 1 gives max(1 - c, 0) = 0 over a positive finite sqrt(2 n c), so the std is 0 clipped at 1 or at 2
- function: estimate_std_db
  mutated: 'c = np.clip(np.asarray(coherence, dtype=None), 1e-6, 1.0)'
  why: the coherence is a float64 FloatArray by contract, and an integer array is promoted to float64 by the float bounds of np.clip, so the values are the same
- function: estimate_std_db
  mutated: 'c = np.clip(np.asarray(coherence, ), 1e-6, 1.0)'
  why: the coherence is a float64 FloatArray by contract, and an integer array is promoted to float64 by the float bounds of np.clip, so the values are the same
- function: find_resonances
  mutated: 'if 0 <= i < len(f) - 1:'
  why: scipy's find_peaks never returns the first or last index (a peak needs a neighbour on each side), so 0 < i holds for every i
- function: find_resonances
  mutated: 'if 0 < i <= len(f) - 1:'
  why: scipy's find_peaks never returns the last index, so i < len(f) - 1 holds for every i
- function: find_resonances
  mutated: 'if 0 < i < len(f) + 1:'
  why: scipy's find_peaks never returns the last index, so i < len(f) - 1 holds for every i
- function: find_resonances
  mutated: 'f_r, peak = None'
  why: the branch runs only for i = 0 or i = len(f) - 1, which scipy's find_peaks never returns (the branch is unreachable)
- function: find_resonances
  mutated: 'f_r, peak = float(None), float(r_db[i])'
  why: the branch runs only for i = 0 or i = len(f) - 1, which scipy's find_peaks never returns (the branch is unreachable)
- function: find_resonances
  mutated: 'f_r, peak = float(f[i]), float(None)'
  why: the branch runs only for i = 0 or i = len(f) - 1, which scipy's find_peaks never returns (the branch is unreachable)
- function: find_resonances
  mutated: 'f_r = float(f[i] + np.clip(shift, None, 0.5) * (f[i + 1] - f[i - 1]) / 2.0)'
  why: at a local maximum (y1 > y0, y1 >= y2) the shift is 0.5 (a - b) / (a + b) with a = y1 - y0 > 0, b = y1 - y2 >= 0, within (-0.5, 0.5], so the clip acts only on a rounding of 1e-16 of a bin (equivalent within the contract)
- function: find_resonances
  mutated: 'peak = float(y1 - 0.25 * (y0 - y2) * np.clip(shift, None, 0.5))'
  why: at a local maximum (y1 > y0, y1 >= y2) the shift is 0.5 (a - b) / (a + b) with a = y1 - y0 > 0, b = y1 - y2 >= 0, within (-0.5, 0.5], so the clip acts only on a rounding of 1e-16 of a bin (equivalent within the contract)
- function: find_resonances
  mutated: 'f_r = float(f[i] + np.clip(shift, -0.5, None) * (f[i + 1] - f[i - 1]) / 2.0)'
  why: at a local maximum (y1 > y0, y1 >= y2) the shift is 0.5 (a - b) / (a + b) with a = y1 - y0 > 0, b = y1 - y2 >= 0, within (-0.5, 0.5], so the clip acts only on a rounding of 1e-16 of a bin (equivalent within the contract)
- function: find_resonances
  mutated: 'peak = float(y1 - 0.25 * (y0 - y2) * np.clip(shift, -0.5, None))'
  why: at a local maximum (y1 > y0, y1 >= y2) the shift is 0.5 (a - b) / (a + b) with a = y1 - y0 > 0, b = y1 - y2 >= 0, within (-0.5, 0.5], so the clip acts only on a rounding of 1e-16 of a bin (equivalent within the contract)
- function: find_resonances
  mutated: 'f_r = float(f[i] + np.clip(shift, -1.5, 0.5) * (f[i + 1] - f[i - 1]) / 2.0)'
  why: at a local maximum (y1 > y0, y1 >= y2) the shift is 0.5 (a - b) / (a + b) with a = y1 - y0 > 0, b = y1 - y2 >= 0, within (-0.5, 0.5], so the clip acts only on a rounding of 1e-16 of a bin (equivalent within the contract)
- function: find_resonances
  mutated: 'peak = float(y1 - 0.25 * (y0 - y2) * np.clip(shift, -1.5, 0.5))'
  why: at a local maximum (y1 > y0, y1 >= y2) the shift is 0.5 (a - b) / (a + b) with a = y1 - y0 > 0, b = y1 - y2 >= 0, within (-0.5, 0.5], so the clip acts only on a rounding of 1e-16 of a bin (equivalent within the contract)
- function: find_resonances
  mutated: 'f_r = float(f[i] + np.clip(shift, -0.5, 1.5) * (f[i + 1] - f[i - 1]) / 2.0)'
  why: at a local maximum (y1 > y0, y1 >= y2) the shift is 0.5 (a - b) / (a + b) with a = y1 - y0 > 0, b = y1 - y2 >= 0, within (-0.5, 0.5], so the clip acts only on a rounding of 1e-16 of a bin (equivalent within the contract)
- function: find_resonances
  mutated: 'peak = float(y1 - 0.25 * (y0 - y2) * np.clip(shift, -0.5, 1.5))'
  why: at a local maximum (y1 > y0, y1 >= y2) the shift is 0.5 (a - b) / (a + b) with a = y1 - y0 > 0, b = y1 - y2 >= 0, within (-0.5, 0.5], so the clip acts only on a rounding of 1e-16 of a bin (equivalent within the contract)
- function: RigidBody.magnitude
  mutated: 'w = 2.0 * np.pi * np.asarray(f_hz, dtype=None)'
  why: frequencies are floats by the contract (an FRF's f_hz), and an integer array times 2.0 pi is the same float64 array, so the dtype changes nothing
- function: RigidBody.magnitude
  mutated: 'w = 2.0 * np.pi * np.asarray(f_hz, )'
  why: frequencies are floats by the contract (an FRF's f_hz), and an integer array times 2.0 pi is the same float64 array, so the dtype changes nothing
- function: welch_averages
  mutated: 'return max(1, int(((duration_s - settle_s) - n_seg) / (0.5 * n_seg)) + 1)'
  why: int() and floor division differ only for a negative quotient, where either count plus one is at most 1 and max(1, ...) gives 1
- function: fit_rigid_body
  mutated: 'rb = RigidBody(m_kg, f0, hi, None)'
  why: the line's RMS is a placeholder while the band grows (magnitude() does not read it) and is replaced by the band's RMS before the line is returned
- function: fit_rigid_body
  mutated: 'rb = RigidBody(m_kg, f0, hi, 1.0)'
  why: the line's RMS is a placeholder while the band grows (magnitude() does not read it) and is replaced by the band's RMS before the line is returned
- function: refine_resonances
  mutated: 'fine = np.linspace(fit.f_lo_hz, fit.f_hi_hz, 64 * max(round((fit.f_hi_hz - fit.f_lo_hz) * df), 1) + 1)'
  why: a finer grid than 64 points per bin; the fitted mode's peak is read to within 1e-4 dB on either, closer on the finer, so no oracle independent of the grid can tell them apart
- function: refine_resonances
  mutated: 'fine = np.linspace(fit.f_lo_hz, fit.f_hi_hz, 64 * max(round((fit.f_hi_hz + fit.f_lo_hz) / df), 1) + 1)'
  why: a finer grid than 64 points per bin; the fitted mode's peak is read to within 1e-4 dB on either, closer on the finer, so no oracle independent of the grid can tell them apart
- function: refine_resonances
  mutated: 'fine = np.linspace(fit.f_lo_hz, fit.f_hi_hz, 64 * max(round((fit.f_hi_hz - fit.f_lo_hz) / df), 2) + 1)'
  why: a mode is fitted on at least 8 uniform FRF points (fit_mode refuses fewer), so its band spans at least 7 bins and the rounded count is never below 2, where the floor of 1 or 2 would act
- function: _crossover_scan
  mutated: first = next((c for k in range(len(grid)) if (c := get(k)) is not None), )
  why: every member of the PID family is a valid controller (its low-pass is capped at 0.45 Nyquist), so a first member always exists and next() never reaches its default
- function: _crossover_scan
  mutated: within = [k for k in later if grid[k] < 1.5 * (grid[checks[-1]] / 3.0) * 3.0]
  why: differs only when a geomspace grid crossover equals 1.5 * 3 * (fc / 3) of an earlier one exactly in floating point; the grid ratio is 200**(1/59), never a factor of exactly 1.5
- function: design_loop
  mutated: ok = np.max(s_all - limit_all, axis=1) < 1e-9
  why: differs only when a member's largest |S| - (S_b - margin) is exactly 1e-9 dB in floating point, a coincidence no FRF within the contract is built to hit
- function: design_loop
  mutated: return [bool(o) if (a) or True else None for o, a in zip(ok, fam.admissible(rho), strict=True)]
  why: every member of the PID family lies in the declared ranges (kp > 0, fd = fc/3 and fi = fc/8 below 0.2 Nyquist, the low-pass capped at 0.45 Nyquist), so admissible is true for each and the branch to None never runs
- function: design_loop
  mutated: return [bool(o) if a else None for o, a in zip(ok, fam.admissible(rho), strict=None)]
  why: ok and admissible(rho) both have one entry per member of the grid, so the zip's lengths are always equal
- function: design_loop
  mutated: return [bool(o) if a else None for o, a in zip(ok, fam.admissible(rho), )]
  why: ok and admissible(rho) both have one entry per member of the grid, so the zip's lengths are always equal
- function: design_loop
  mutated: return [bool(o) if a else None for o, a in zip(ok, fam.admissible(rho), strict=False)]
  why: ok and admissible(rho) both have one entry per member of the grid, so the zip's lengths are always equal
- function: design_loop
  mutated: return _with_x(best, np.clip(x, None, hi))
  why: at is given x0 and points on the segment from x0 to SLSQP's solution, both within the box (SLSQP keeps its iterates within its bounds), so the clip's other side never acts
- function: design_loop
  mutated: return _with_x(best, np.clip(x, lo, None))
  why: at is given x0 and points on the segment from x0 to SLSQP's solution, both within the box (SLSQP keeps its iterates within its bounds), so the clip's other side never acts
- function: design_loop
  mutated: key = np.asarray(x, dtype=None).tobytes()
  why: 'the memo key of SLSQP''s iterate: x is a float64 array already, so its bytes are the same'
- function: design_loop
  mutated: key = np.asarray(x, ).tobytes()
  why: 'the memo key of SLSQP''s iterate: x is a float64 array already, so its bytes are the same'
- function: design_loop
  mutated: 'if not memo or memo[0][1] != key:'
  why: the memo only saves recomputing |S| for an x just seen; comparing the cached value with the key is always unequal, so |S| is recomputed each time, the same values (speed only)
- function: design_loop
  mutated: return np.zeros(4) if (r is None) and False else np.asarray(r[1][:, :n_f] @ w_obj)
  why: 'sens returns None only for a rho outside the declared ranges, and rho = exp(clip(x, lo, hi)) lies inside them (lo and hi are within the ranges): the branch is dead'
- function: design_loop
  mutated: return np.zeros(None) if r is None else np.asarray(r[1][:, :n_f] @ w_obj)
  why: 'sens returns None only for a rho outside the declared ranges, and rho = exp(clip(x, lo, hi)) lies inside them (lo and hi are within the ranges): the branch is dead'
- function: design_loop
  mutated: return np.zeros(5) if r is None else np.asarray(r[1][:, :n_f] @ w_obj)
  why: 'sens returns None only for a rho outside the declared ranges, and rho = exp(clip(x, lo, hi)) lies inside them (lo and hi are within the ranges): the branch is dead'
- function: design_loop
  mutated: return np.zeros((len(f_all), 4)) if (r is None) and False else np.asarray(-r[1].T)
  why: 'sens returns None only for a rho outside the declared ranges, and rho = exp(clip(x, lo, hi)) lies inside them (lo and hi are within the ranges): the branch is dead'
- function: design_loop
  mutated: return np.zeros(None) if r is None else np.asarray(-r[1].T)
  why: 'sens returns None only for a rho outside the declared ranges, and rho = exp(clip(x, lo, hi)) lies inside them (lo and hi are within the ranges): the branch is dead'
- function: design_loop
  mutated: return np.zeros((len(f_all), 5)) if r is None else np.asarray(-r[1].T)
  why: 'sens returns None only for a rho outside the declared ranges, and rho = exp(clip(x, lo, hi)) lies inside them (lo and hi are within the ranges): the branch is dead'
