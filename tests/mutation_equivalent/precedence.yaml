# Surviving mutants of scripts/mutation.py's module precedence that no test can tell apart from the code, each with why.
# An entry names the function and the mutated line(s) as mutmut writes them (the diff's + lines, stripped, joined by
# " / "). An entry that matches no surviving mutant is stale, and the script says so.

- function: _same
  mutated: return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=None))
  why: the lengths are compared first, so zip never meets two of unequal length
- function: _same
  mutated: return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, ))
  why: the lengths are compared first, so zip never meets two of unequal length
- function: _same
  mutated: return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=False))
  why: the lengths are compared first, so zip never meets two of unequal length
- function: resolve
  mutated: return Resolved(with_values(scenario, over) if (over) or True else scenario, sources)
  why: with nothing to lay over, with_values rebuilds CampaignSettings from its own flat values, an equal object
