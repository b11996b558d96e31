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
