"""Write ``tests/core/study/pinned_results.json``: the record of every pinned campaign (ift_ros/testing/pinned.py).

Run it only when a change of the results is intended, then update the README's figures with it; the test
(``tests/core/study/test_pinned_results.py``) judges the recomputed campaigns against this record by the one rule of
:func:`ift_ros.core.study.crosscheck.compare`. ``.venv/bin/python scripts/pin_results.py``
"""

from __future__ import annotations

import json

from ift_ros.testing.pinned import PINNED, PINNED_PATH


def main() -> int:
    record = {}
    for name, compute in PINNED.items():
        record[name] = compute()
        print(f"{name}: {len(record[name]['rho_history'])} rows", flush=True)
    PINNED_PATH.write_text(json.dumps(record, indent=1) + "\n")  # repr floats: the record is exact
    print(f"wrote {PINNED_PATH}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
