#!/usr/bin/env python3
"""A whole `sprig sdf MASK -o field.dds` run against its own transform time, for several builds
in the same rounds (docs/perf/sdf-memory-wall.md).

  benches/sdf_whole_run.py MASK NAME=BINARY [NAME=BINARY ...] [--rounds 9] [--threads 1,2]
      [--output /dev/shm/field.dds] [--method exact]

Each round runs every build at every thread count (`RAYON_NUM_THREADS`), interleaved. Wall time
is taken by this script, `transform_ms` from sprig's `--json` summary, user and system time and
minor page faults from `getrusage`. The output goes to a temporary folder, or to `--output` (a
path on tmpfs, `/dev/shm/...`, keeps disk writeback out of the figures; its extension picks the
format). Prints medians, wall minus transform, and the median and
range of the per-run ratio wall / transform, with `uptime` before and after.
"""
import argparse
import json
import os
import resource
import statistics
import subprocess
import tempfile
import time


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("mask")
    parser.add_argument("builds", nargs="+", help="NAME=BINARY")
    parser.add_argument("--rounds", type=int, default=9)
    parser.add_argument("--threads", default="1,2")
    parser.add_argument("--output", help="the output file (default: field.dds in a temporary folder)")
    parser.add_argument("--method", help="passed as --method")
    args = parser.parse_args()
    builds = [build.split("=", 1) for build in args.builds]
    threads = args.threads.split(",")
    runs = {}
    print(subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    with tempfile.TemporaryDirectory() as folder:
        output = args.output or os.path.join(folder, "field.dds")
        method = ["--method", args.method] if args.method else []
        for _ in range(args.rounds):
            for count in threads:
                for name, binary in builds:
                    env = dict(os.environ, RAYON_NUM_THREADS=count)
                    before = resource.getrusage(resource.RUSAGE_CHILDREN)
                    started = time.perf_counter()
                    summary = subprocess.run(
                        [binary, "sdf", args.mask, "-o", output, "--json", *method], env=env, capture_output=True, check=True
                    ).stdout
                    wall = (time.perf_counter() - started) * 1e3
                    after = resource.getrusage(resource.RUSAGE_CHILDREN)
                    runs.setdefault((name, count), []).append(
                        {
                            "wall": wall,
                            "transform": json.loads(summary)["transform_ms"],
                            "user": (after.ru_utime - before.ru_utime) * 1e3,
                            "sys": (after.ru_stime - before.ru_stime) * 1e3,
                            "faults": after.ru_minflt - before.ru_minflt,
                        }
                    )
    print(subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    print(f"{'build':<10} {'threads':>7} {'wall':>8} {'transform':>9} {'rest':>8} {'ratio':>6} {'range':>10}"
          f" {'user':>6} {'sys':>6} {'faults':>7}")
    for count in threads:
        for name, _ in builds:
            rows = runs[(name, count)]
            median = lambda key: statistics.median(row[key] for row in rows)
            ratios = [row["wall"] / row["transform"] for row in rows]
            rest = statistics.median(row["wall"] - row["transform"] for row in rows)
            print(f"{name:<10} {count:>7} {median('wall'):8.1f} {median('transform'):9.1f} {rest:8.1f}"
                  f" {statistics.median(ratios):6.2f} {min(ratios):4.2f}-{max(ratios):4.2f}"
                  f" {median('user'):6.0f} {median('sys'):6.0f} {median('faults'):7.0f}")


if __name__ == "__main__":
    main()
