#!/usr/bin/env python3
"""Per run of every setting that learns the teacher's competence: the estimate of M over a session.

Reads an `ibps sweep` results file (complete runs only; rows of unfinished runs are ignored, as
`ibps table` ignores them) and prints, for each setting whose rows carry `competence`, one line
per run: the posterior mean of M after the given interactions, the 90% interval at the last one,
the number of the expert's mistakes, and whether that interval contains the teacher's M (the setting's `teacher.noise.param`). Then
the count of runs whose final interval contains it, with its Wilson 95% score interval, and the
median ratio of the final interval's ends. Reads `.jsonl.gz` too. Python standard library only.

    python3 scripts/competence_runs.py results/competence.jsonl --at 10 --at 30
"""

import argparse
import gzip
import json
import statistics
import sys
from collections import defaultdict


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("results")
    p.add_argument("--at", type=int, action="append", default=[], help="also show the mean after this interaction (repeatable)")
    a = p.parse_args()

    header, rows, errors = None, defaultdict(dict), defaultdict(int)
    opener = gzip.open if a.results.endswith(".gz") else open
    with opener(a.results, "rt") as f:
        for line in f:
            try:
                d = json.loads(line)
            except json.JSONDecodeError:
                continue  # a half-written last line
            if "header" in d:
                header = d["header"]
            elif "competence" in d:
                rows[(d["setting"], d["run"])][d["interaction"]] = d["competence"]
                errors[(d["setting"], d["run"])] += bool(d.get("expert_error"))
    if header is None:
        raise SystemExit(f"{a.results}: no header")
    t_last = header["interactions"]
    for s in header["settings"]:
        label = s["label"]
        m_e = (s.get("teacher", {}).get("noise") or {}).get("param")
        runs = sorted(r for (lab, r), v in rows.items() if lab == label and len(v) == t_last)
        if not runs:
            continue
        print(f"{label} (teacher's M = {m_e}): {len(runs)} complete runs")
        inside, ratios = 0, []
        for r in runs:
            c = rows[(label, r)]
            path = " -> ".join(f"{c[t]['mean']:.2f}" for t in sorted(a.at) if t in c)
            last = c[t_last]
            ok = m_e is not None and last["lo"] <= m_e <= last["hi"]
            inside += ok
            ratios.append(last["hi"] / last["lo"])
            print(
                f"  run {r:2d}: {path + ' -> ' if path else ''}{last['mean']:.2f} "
                f"[{last['lo']:.2f}, {last['hi']:.2f}] at t = {t_last}, {errors[(label, r)]} expert errors"
                f"{'' if ok else '  (excludes M_E)'}"
            )
        means = ", ".join(
            f"t = {t}: {statistics.mean(rows[(label, r)][t]['mean'] for r in runs):.2f}"
            for t in sorted(set(a.at) | {t_last})
            if all(t in rows[(label, r)] for r in runs)
        )
        print(f"  mean over runs of the posterior mean of M: {means}")
        print(f"  expert errors per run: mean {statistics.mean(errors[(label, r)] for r in runs):.1f} of {t_last}")
        lo, hi = wilson(inside, len(runs))
        print(
            f"  final 90% interval contains M_E in {inside} of {len(runs)} runs "
            f"({inside / len(runs):.0%}, Wilson 95% interval [{lo:.0%}, {hi:.0%}]); "
            f"median hi/lo {statistics.median(ratios):.1f}"
        )
    return 0


def wilson(k, n, z=1.959964):
    """The Wilson score interval of a binomial proportion k / n (95% by default)."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * ((p * (1 - p) / n + z * z / (4 * n * n)) ** 0.5) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


if __name__ == "__main__":
    sys.exit(main())
