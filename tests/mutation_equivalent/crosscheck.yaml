# Surviving mutants of scripts/mutation.py's module crosscheck that no test can tell apart from the code, each with
# why. An entry names the function and the mutated line(s) as mutmut writes them (the diff's + lines, stripped, joined
# by " / "). An entry that matches no surviving mutant is stale, and the script says so.

- function: max_rel_difference
  mutated: scale = np.max(mag, axis=0, )
  why: 'axis=0 is the leading axis: without keepdims scale drops a leading axis of length 1 and broadcasts against diff to the same quotient'
- function: max_rel_difference
  mutated: scale = np.max(mag, axis=0, keepdims=False)
  why: 'axis=0 is the leading axis: without keepdims scale drops a leading axis of length 1 and broadcasts against diff to the same quotient'
- function: max_rel_difference
  mutated: safe = np.where(scale > 0, scale, 2.0)
  why: safe's fill value is read only where scale is 0, and there rel takes the other branch of its np.where (any nonzero fill gives the same)
- function: compare
  mutated: 'for i, (x, y) in enumerate(zip(mine, theirs, strict=None)):'
  why: the lengths are compared on the line before (unequal ones return), so zip never meets sequences of other lengths
- function: compare
  mutated: 'for i, (x, y) in enumerate(zip(mine, theirs, )):'
  why: the lengths are compared on the line before (unequal ones return), so zip never meets sequences of other lengths
- function: compare
  mutated: 'for i, (x, y) in enumerate(zip(mine, theirs, strict=False)):'
  why: the lengths are compared on the line before (unequal ones return), so zip never meets sequences of other lengths
- function: python_control_loop
  mutated: sec = control.ss(control.tf(list(row[:3]), list(row[3:]), None))
  why: dt None is python-control's unspecified timebase; in series with the plant's discrete ts the loop has dt ts and the same A, B, C, D (identical matrices on the 4-state wafer stage)
- function: python_control_loop
  mutated: p_sys = control.ss(ss.a, ss.b.reshape(-1, 1), ss.c.reshape(1, -1), np.array([[ss.d]]), None)
  why: dt None is python-control's unspecified timebase; in series with the controller's discrete ts the loop has dt ts and the same A, B, C, D (identical matrices on the 4-state wafer stage)
- function: python_control_loop
  mutated: p_sys = control.ss(ss.a, ss.b.reshape(-1, ), ss.c.reshape(1, -1), np.array([[ss.d]]), ts)
  why: control.ss reads a 1-D B as the column of nstates rows, the (n, 1) the line builds
- function: python_control_loop
  mutated: p_sys = control.ss(ss.a, ss.b.reshape(-2, 1), ss.c.reshape(1, -1), np.array([[ss.d]]), ts)
  why: 'numpy''s reshape infers the size of a negative entry, -2 as -1: the same (n, 1) B'
- function: python_control_loop
  mutated: p_sys = control.ss(ss.a, ss.b.reshape(-1, 1), ss.c.reshape(-1), np.array([[ss.d]]), ts)
  why: control.ss reads a 1-D C as the row of nstates columns, the (1, n) the line builds
- function: python_control_loop
  mutated: p_sys = control.ss(ss.a, ss.b.reshape(-1, 1), ss.c.reshape(1, -2), np.array([[ss.d]]), ts)
  why: 'numpy''s reshape infers the size of a negative entry, -2 as -1: the same (1, n) C'
- function: python_control_loop
  mutated: return control.feedback(control.series(c_sys, p_sys), )
  why: control.feedback's sys2 defaults to 1, what the line passes (sign -1 either way)
- function: python_control_response
  mutated: resp = control.forced_response(loop, T=None, U=r_m)
  why: for a discrete system without T, forced_response takes arange(len(U)) * dt, the T the line passes
- function: python_control_response
  mutated: resp = control.forced_response(loop, U=r_m)
  why: for a discrete system without T, forced_response takes arange(len(U)) * dt, the T the line passes
