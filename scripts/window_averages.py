#!/usr/bin/env python3
"""Averages of a run's raw-actor snapshots, built after the run and evaluated on the training
evaluation's episodes: a paired comparison with the run's own evaluations.

The run must have kept `policies/policy-raw-<env step>.json` (`learner.actor_avg_rate` on and
`policy_interval` set). For each evaluation step in [FROM, TO] with a snapshot, each scheme's
average is written by `trainer average` and rolled out by `trainer eval --episodes 10 --seed
<run seed + 1>` (the training loop's evaluation, so `u1` reproduces `eval_raw_return_mean`).

Schemes: `uK` = uniform over the last K snapshots; `gR:K` = geometric weights over the last K,
`q^k` with `q = (1 - R)^S` (k = 0 for the newest, S = updates between snapshots), a rough
stand-in for a Polyak average of rate R.

    scripts/window_averages.py RUN_DIR FROM TO u1 u4 u16 g5e-5:16 > out.csv

Prints CSV: env_step, the run's logged (averaged) and raw returns, one column per scheme.
Only the Python standard library and a built trainer (`--trainer`, default
target/release/trainer) are needed.
"""
import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile


def weights(scheme, updates_between):
    if scheme.startswith("u"):
        return [1.0] * int(scheme[1:])
    if scheme.startswith("g"):
        rate, k = scheme[1:].split(":")
        q = (1.0 - float(rate)) ** updates_between
        return [q ** (int(k) - 1 - i) for i in range(int(k))]
    sys.exit(f"unknown scheme {scheme!r}: use uK or gR:K")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir")
    ap.add_argument("first", type=int)
    ap.add_argument("last", type=int)
    ap.add_argument("schemes", nargs="+")
    ap.add_argument("--trainer", default="target/release/trainer")
    ap.add_argument("--episodes", type=int, default=10)
    a = ap.parse_args()
    rows = {int(r["env_step"]): r for r in csv.DictReader(open(f"{a.run_dir}/metrics.csv"))}
    seed = json.load(open(f"{a.run_dir}/meta.json"))["seed"]
    cfg = open(f"{a.run_dir}/config.yaml").read()
    interval = next(int(float(l.split(":")[1])) for l in cfg.splitlines()
                    if l.startswith("policy_interval:"))
    per_step = next(float(l.split(":")[1]) for l in cfg.splitlines()
                    if l.startswith("updates_per_step:"))
    raw = lambda s: f"{a.run_dir}/policies/policy-raw-{s:08d}.json"
    out = csv.writer(sys.stdout)
    out.writerow(["env_step", "logged", "raw_logged"] + a.schemes)
    with tempfile.TemporaryDirectory() as tmp:
        avg = os.path.join(tmp, "average.json")
        for step in sorted(s for s in rows if a.first <= s <= a.last and os.path.exists(raw(s))):
            values = []
            for scheme in a.schemes:
                w = weights(scheme, interval * per_step)
                steps = [step - interval * (len(w) - 1 - i) for i in range(len(w))]
                pairs = [(s, x) for s, x in zip(steps, w) if s >= 0 and os.path.exists(raw(s))]
                subprocess.run([a.trainer, "average", "--out", avg, "--weights",
                                ",".join(repr(x) for _, x in pairs)] + [raw(s) for s, _ in pairs],
                               check=True, capture_output=True)
                res = subprocess.run([a.trainer, "eval", avg, "--episodes", str(a.episodes),
                                      "--seed", str(seed + 1), "--json"],
                                     check=True, capture_output=True, text=True)
                values.append(round(json.loads(res.stdout)["return_mean"], 1))
            r = rows[step]
            out.writerow([step, round(float(r["eval_return_mean"]), 1),
                          round(float(r["eval_raw_return_mean"]), 1)] + values)
            sys.stdout.flush()


if __name__ == "__main__":
    main()
