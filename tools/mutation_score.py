"""Mutation score per module from mutmut's results (``make mutation`` prints it).

Reads ``mutmut results --all true`` on stdin (lines ``    <mutant>: <status>``) and prints, per
module and in total, killed / tested and the survivors. Score = (killed + timeout) / (all -
skipped - not checked); mutants no selected test reaches ("no tests") count as survivors.
"""

from __future__ import annotations

import re
import sys
from collections import Counter, defaultdict

KILLED = {"killed", "timeout", "caught by type check", "segfault"}
UNTESTED = {"skipped", "not checked"}


def module_of(mutant: str) -> str:
    # repro.metrics.x_residual_rms__mutmut_3, repro.claims.xǁWindowǁbounds__mutmut_2
    return re.split(r"\.x[_ǁ]", mutant, maxsplit=1)[0]


def main() -> int:
    by_module: dict[str, Counter] = defaultdict(Counter)
    survivors: dict[str, list[str]] = defaultdict(list)
    for line in sys.stdin:
        m = re.match(r"\s+(\S+): (.+)$", line)
        if not m:
            continue
        name, status = m.group(1), m.group(2).strip()
        mod = module_of(name)
        by_module[mod][status] += 1
        if status not in KILLED | UNTESTED:
            survivors[mod].append(f"{name} ({status})")
    if not by_module:
        print("no mutmut results: run `mutmut run` first", file=sys.stderr)
        return 1
    total = Counter()
    print(f"{'module':32s} {'killed':>7s} {'tested':>7s} {'score':>7s}  survived  no tests")
    for mod in sorted(by_module):
        c = by_module[mod]
        total.update(c)
        tested = sum(c.values()) - sum(c[s] for s in UNTESTED)
        killed = sum(c[s] for s in KILLED)
        if not tested:
            print(f"{mod:32s} {'not run':>7s}")
            continue
        score = 100.0 * killed / tested
        print(f"{mod:32s} {killed:7d} {tested:7d} {score:6.1f}%  {c['survived']:8d}  "
              f"{c['no tests']:8d}")
    tested = sum(total.values()) - sum(total[s] for s in UNTESTED)
    killed = sum(total[s] for s in KILLED)
    print(f"{'total':32s} {killed:7d} {tested:7d} {100.0 * killed / max(tested, 1):6.1f}%  "
          f"{total['survived']:8d}  {total['no tests']:8d}")
    if "-v" in sys.argv:
        for mod in sorted(survivors):
            print(f"\n{mod}: {len(survivors[mod])} not killed")
            for s in survivors[mod]:
                print(f"  {s}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
