#!/usr/bin/env python3
"""Replays every real recording with PNS and with the naive baseline
(config/baseline.toml), scores both with `pns eval --json` and prints the
table of docs/real-recordings.md (Markdown) on stdout.

    tools/scripts/real-recordings.py [--data ../shared/data] [--pns target/release/pns] [--out out/real]

Each recording's main metric (lower is better) is the one `pns eval` names:
IPIN the 75th percentile of the landmark error (the competition's), Tyrex
the heading RMS of the unit against motion capture, IPOL the loop closure
(the walk ends at its start; distance and steps, over the protocol's walk
and over the whole recording, are shown beside it; the baseline uses the
same step detector). `--json FILE` also writes every
evaluation. The coverage column is the share of the truth's walk the
track spans (and of its steps, where the truth has them): `pns eval`
fails a track that covers too little (exit 1, `failed` in its JSON), and
the row says FAILED instead of comparing its scores.
"""

import argparse
import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def run(cmd, ok=(0,)):
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode not in ok:
        sys.stderr.write(f"{' '.join(cmd)}: exit {done.returncode}\n{done.stderr}\n")
        raise SystemExit(1)
    return done.stdout


# The configuration for each collection's device (../shared/data/README.md
# says which): every device calibrates its magnetometer itself; the phones
# are not on the trunk, so their steps are not the pelvis's pendulum.
DEVICE_CONFIG = {
    "ipin": "phone.toml",  # phones held upright in front of the chest
    "tyrex": "phone.toml",  # phones in the hand, pockets, at the ear
    "ipol": "calibrated-magnetometer.toml",  # an Xsens at the lower back
}


def evaluate(pns, truth, input_csv, out, config):
    cmd = [pns, "replay", input_csv, "--out", out, "--in-process"]
    if config:
        cmd += ["--config", config]
    run(cmd)
    # Exit 1: the track covers too little of the truth; the JSON says why.
    return json.loads(run([pns, "eval", "--truth", truth, "--track", os.path.join(out, "track.csv"), "--json"],
                          ok=(0, 1)))


def fmt(v, digits=2):
    return "–" if v is None else f"{v:.{digits}f}"


def coverage(e):
    """How much of the truth the track covers, FAILED when too little."""
    c = e.get("coverage") or {}
    text = f"{100 * c.get('time_span', 0):.0f} %"
    if c.get("steps_covered") is not None:
        text += f", steps {100 * c['steps_covered']:.0f} %"
    return ("**FAILED** " if e.get("failed") else "") + text


def detail(e):
    """The secondary numbers of one evaluation, by format."""
    f = e["truth_format"]
    if f == "ipin":
        return f"p50 {fmt(e['horizontal_p50_m'], 1)} m, end {fmt(e['end_error_m'], 1)} m"
    if f == "tyrex":
        return (f"walk dir {fmt(e['walk_direction_rms_deg'], 0)}°, "
                f"p75 {fmt(e['horizontal_p75_m'], 1)} m")
    if f == "ipol":
        walk = e.get("walk_step_count_error")
        steps = (f"steps {walk:+d} in the walk ({e['step_count_error']:+d} in all)" if walk is not None
                 else f"steps {e['step_count_error']:+d}")
        walked = e.get("walk_distance_error_pct")
        distance = (f"distance {walked:+.1f} % over the walk" if walked is not None
                    else f"distance {fmt(e['distance_error_m'], 1)} m")
        return f"{steps}, {distance}, U-turn {fmt(e['turn_error_deg'], 0)}°"
    return f"p75 {fmt(e['horizontal_p75_m'], 1)} m"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=os.path.join(ROOT, "..", "shared", "data"))
    parser.add_argument("--pns", default=os.path.join(
        os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target")), "release", "pns"))
    parser.add_argument("--out", default=os.path.join(ROOT, "out", "real"))
    parser.add_argument("--baseline", default=os.path.join(ROOT, "config", "baseline.toml"))
    parser.add_argument("--config",
                        help="configuration for every PNS run (default: by the collection's device, "
                             "see DEVICE_CONFIG)")
    parser.add_argument("--json", help="write every evaluation to this file")
    args = parser.parse_args()

    rows, everything, wins, total = [], [], 0, 0
    for collection in sorted(os.listdir(args.data)):
        cdir = os.path.join(args.data, collection)
        if not os.path.isdir(cdir):
            continue
        for name in sorted(os.listdir(cdir)):
            rdir = os.path.join(cdir, name)
            input_csv = os.path.join(rdir, "input.csv")
            if not os.path.isfile(input_csv):
                continue
            config = args.config or os.path.join(ROOT, "config", DEVICE_CONFIG[collection])
            pns = evaluate(args.pns, rdir, input_csv, os.path.join(args.out, "pns", collection, name), config)
            base = evaluate(args.pns, rdir, input_csv, os.path.join(args.out, "baseline", collection, name),
                            args.baseline)
            everything.append({"recording": f"{collection}/{name}", "pns": pns, "baseline": base})
            m, b = pns["main_metric"], base["main_metric"]
            # A failed evaluation's scores are not the walk's: no comparison.
            scored = not pns.get("failed") and not base.get("failed")
            better = scored and m is not None and b is not None and m["value"] < b["value"]
            total += 1
            wins += better
            unit = m["unit"] if m else ""
            rows.append(
                f"| {collection}/{name} | {m['name'] if m else '–'} | "
                f"{fmt(m and m['value'])} {unit} | {fmt(b and b['value'])} {unit} | "
                f"{'yes' if better else '**no**'} | {detail(pns)} | {detail(base)} | "
                f"{coverage(pns)} | {coverage(base)} |")
    print("| recording | main metric | PNS | baseline | PNS better | PNS, other | baseline, other "
          "| PNS coverage | baseline coverage |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(r)
    print()
    print(f"PNS beats the baseline on {wins} of {total} recordings.")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(everything, f, indent=1)


if __name__ == "__main__":
    main()
