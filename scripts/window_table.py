#!/usr/bin/env python3
"""Mean (lowest) evaluation per stretch of env steps, one column per averaging scheme, from the
CSV that `scripts/window_averages.py` writes (several of its outputs may be given; a step's
first value per column wins). Prints the Markdown table of docs/RESULTS.md ("A uniform window
of snapshots").

    scripts/window_table.py results/sparse/windows-dacavg-w-p20-s0.csv \
        --span 100000-116000 --span 158000-168000

A cell with fewer values than evaluations in its stretch says how many it has ([n/m]).
Standard library only.
"""
import argparse
import csv
import sys

NAMES = {"logged": "the run's average", "raw_logged": "the actor"}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("csv", nargs="+", help="window_averages.py output(s)")
    ap.add_argument("--span", action="append", required=True, help="FROM-TO in env steps")
    ap.add_argument("--interval", type=int, default=1000, help="env steps between evaluations")
    args = ap.parse_args()
    rows, cols = {}, []
    for f in args.csv:
        with open(f, newline="") as fh:
            reader = csv.DictReader(fh)
            cols += [k for k in reader.fieldnames or [] if k != "env_step" and k not in cols]
            for r in reader:
                d = rows.setdefault(int(r["env_step"]), {})
                for k, v in r.items():
                    if k != "env_step" and v != "":
                        d.setdefault(k, float(v))
    spans = []
    for span in args.span:
        try:
            lo, hi = (int(float(x)) for x in span.split("-"))
        except ValueError:
            sys.exit(f"bad range {span!r}: use FROM-TO in env steps, e.g. 100000-116000")
        spans.append((lo, hi))
    print("| env steps | " + " | ".join(NAMES.get(c, c) for c in cols) + " |")
    print("|---" * (len(cols) + 1) + "|")
    for lo, hi in spans:
        want = (hi - lo) // args.interval + 1
        cells = []
        for c in cols:
            v = [rows[s][c] for s in sorted(rows) if lo <= s <= hi and c in rows[s]]
            if not v:
                cells.append("–")
                continue
            short = "" if len(v) == want else f" [{len(v)}/{want}]"
            cells.append(f"{sum(v) / len(v):.0f} ({min(v):.0f}){short}")
        print(f"| {lo // 1000}k–{hi // 1000}k | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
