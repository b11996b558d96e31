# Surviving mutants of scripts/mutation.py's module declare that no test can tell apart from the code, each with why.
# An entry names the function and the mutated line(s) as mutmut writes them (the diff's + lines, stripped, joined by
# " / "). An entry that matches no surviving mutant is stale, and the script says so.

- function: flat_declared
  mutated: kind = DOUBLE_ARRAY if (kind == DOUBLE) or True else kind
  why: a flattened tuple of groups holds doubles only (from_flat reads each of its fields as a double array), so kind is DOUBLE there
- function: from_flat
  mutated: assert g is not None or nested is not None
  why: a field without a setting is a group, and flat_declared(cls), called first, has asserted that its nested class exists
- function: from_mapping
  mutated: kwargs[d.name] = d.setting.check(None, _tuples(v))
  why: the name is read only by the InvalidParameterError, which the except at once rewords from where, its value and its rule
