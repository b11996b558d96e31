# Surviving mutants of scripts/mutation.py's module true_sensitivity that no test can tell apart from the code, each
# with why. An entry names the function and the mutated line(s) as mutmut writes them (the diff's + lines, stripped,
# joined by " / "). An entry that matches no surviving mutant is stale, and the script says so.

- function: true_sensitivity
  mutated: 'f = true_grid(plant.ts_s) if f_hz is None else np.asarray(f_hz, dtype=None)'
  why: f_hz is float64 by its type (FloatArray), so asarray keeps the same values and dtype without dtype=float
- function: true_sensitivity
  mutated: 'f = true_grid(plant.ts_s) if f_hz is None else np.asarray(f_hz, )'
  why: f_hz is float64 by its type (FloatArray), so asarray keeps the same values and dtype without dtype=float
- function: true_sensitivity
  mutated: 'inner = np.arange(len(f) - 1)'
  why: equivalent in result; it refines more points (also the first when it beats its neighbour and, wrapped, the last) and s_peak and g are maxima over every search, so an extra search never lowers them; every point the contract names is refined as before
- function: true_sensitivity
  mutated: 'local = inner[(s_db[inner] >= s_db[inner + 1]) & (s_db[inner] >= s_db[inner + 1])]'
  why: equivalent in result; it refines more points (every point at least its right neighbour), a superset of the local maxima, and s_peak and g are maxima over every search, so an extra search never lowers them
- function: true_sensitivity
  mutated: 'local = inner[(s_db[inner] >= s_db[inner - 1]) & (s_db[inner] >= s_db[inner - 1])]'
  why: equivalent in result; it refines more points (every point at least its left neighbour), a superset of the local maxima, and s_peak and g are maxima over every search, so an extra search never lowers them
- function: true_sensitivity
  mutated: 'for k in sorted({i, *local[s_db[local] > s_peak - REFINE_WITHIN_DB].tolist()}):'
  why: differs only when a grid peak reads bit for bit 1 dB below the largest, a float coincidence; 0.9 dB refined and 1.1 dB not pin the side
- function: true_sensitivity
  mutated: 'if not hi >= lo:'
  why: with lo == hi the bounded search returns x = lo after one evaluation, the grid point's own |S| again (to rounding), which s_peak and g already hold
- function: true_sensitivity
  mutated: 'r = opt.minimize_scalar(neg_s_db, bounds=(lo, hi), method=None, options={"xatol": 1e-6 * float(f[k])})'
  why: scipy's minimize_scalar takes method None with bounds as "bounded", what the line passes
- function: true_sensitivity
  mutated: 'r = opt.minimize_scalar(neg_s_db, bounds=(lo, hi), options={"xatol": 1e-6 * float(f[k])})'
  why: scipy's minimize_scalar defaults to "bounded" when bounds are given, what the line passes
- function: true_sensitivity
  mutated: 'if s_k >= s_peak:'
  why: differs only when a search reads bit for bit the largest |S| so far; both frequencies then hold the same max |S|, and either is where it is
