#!/usr/bin/env python3
"""sprig's graph beside ninja and make on the same synthetic graph, in the same rounds.

  benches/graph_peers.py DIR [--assets 10000] [--rounds 3] [--sprig target/release/sprig]
                             [--peers ../shared/bench/graph_peers.py] [--json OUT]
                             [--no-full] [--no-make] [--only-sprig]

The graph comes from the shared peers script (`graph_peers.py gen N DIR`): N masks of 4 KiB, each
copied twice (stage 1 and stage 2), as build.ninja and a Makefile. sprig gets the same graph as a
manifest: for each mask a `copy` asset of the mask and a `copy` asset of that copy. Each round
times, for every tool in turn: a full build from nothing, a no-op, and a rebuild after one mask's
bytes changed (one pixel flipped). Reports medians and the median of per-round ratios to ninja,
of wall time and of CPU time (user + system), each tool's peak resident memory, and the sizes of
sprig's own files.
Everything stays under DIR.
"""
import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)


PEAK_RSS = {}
# CPU time (user + system, seconds) of the last run: steadier than wall time on a shared machine.
LAST_CPU = [0.0]


def run(cmd, cwd):
    """Wall time of one run; its peak resident memory (KiB) goes to PEAK_RSS[cmd[0]]."""
    started = time.perf_counter()
    child = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(child.pid, 0)
    elapsed = time.perf_counter() - started
    child.returncode = os.waitstatus_to_exitcode(status)
    if child.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed with {child.returncode}")
    PEAK_RSS.setdefault(cmd[0], []).append(usage.ru_maxrss)
    LAST_CPU[0] = usage.ru_utime + usage.ru_stime
    return elapsed


def flip_one(directory):
    masks = sorted(os.listdir(os.path.join(directory, "assets-src", "masks")))
    path = os.path.join(directory, "assets-src", "masks", masks[len(masks) // 2])
    with open(path, "r+b") as f:
        f.seek(18 + 2080)
        byte = f.read(1)
        f.seek(18 + 2080)
        f.write(bytes([255 - byte[0]]))


def clean(directory):
    for sub in ("s1", "s2"):
        shutil.rmtree(os.path.join(directory, "out", sub), ignore_errors=True)
        os.makedirs(os.path.join(directory, "out", sub))
    for name in (".ninja_log", ".ninja_deps"):
        try:
            os.remove(os.path.join(directory, name))
        except FileNotFoundError:
            pass
    shutil.rmtree(os.path.join(directory, "build-out"), ignore_errors=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dir")
    parser.add_argument("--assets", type=int, default=10000)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--sprig", default=os.path.join(REPO, "target", "release", "sprig"))
    parser.add_argument("--peers", default=os.path.join(REPO, "..", "shared", "bench", "graph_peers.py"))
    parser.add_argument("--json")
    parser.add_argument("--no-full", action="store_true", help="time only no-op and one-change rebuilds "
                        "(each round first brings every tool up to date, untimed)")
    parser.add_argument("--no-make", action="store_true", help="leave make out (its full builds are slow)")
    parser.add_argument("--only-sprig", action="store_true", help="time sprig alone (no peer)")
    args = parser.parse_args()
    if not os.path.exists(args.peers):
        sys.exit(f"{args.peers}: the shared peers script is not there; pass --peers")
    for tool in ("ninja", "make"):
        if (tool == "make" and (args.no_make or args.only_sprig)) or (tool == "ninja" and args.only_sprig):
            continue
        if not shutil.which(tool):
            sys.exit(f"{tool} not found (apt-get install ninja-build make)")
    subprocess.run([sys.executable, args.peers, "gen", str(args.assets), args.dir], check=True)
    with open(os.path.join(args.dir, "assets-src", "sprig.toml"), "w") as f:
        for i in range(args.assets):
            f.write(f'[copy.a{i:05d}-s1]\nsource = "masks/a{i:05d}.tga"\n[copy.a{i:05d}]\nfrom = "a{i:05d}-s1"\n')
    sprig = os.path.abspath(args.sprig)
    tools = {
        "ninja -j2": ["ninja", "-j2"],
        "make -j2 -rR": ["make", "-j2", "-rR"],
        "sprig -j2": [sprig, "build", "--all", "-j2"],
    }
    if args.no_make or args.only_sprig:
        del tools["make -j2 -rR"]
    if args.only_sprig:
        del tools["ninja -j2"]
    scenarios = ["noop", "one_changed"] if args.no_full else ["full", "noop", "one_changed"]
    times = {tool: {scenario: [] for scenario in scenarios} for tool in tools}
    cpu = {tool: {scenario: [] for scenario in scenarios} for tool in tools}
    for round_index in range(args.rounds):
        for tool, cmd in tools.items():
            if args.no_full:
                run(cmd, args.dir)  # catch up with the masks other tools' rounds changed
                PEAK_RSS.get(cmd[0], []).clear()
            else:
                clean(args.dir)
                times[tool]["full"].append(run(cmd, args.dir))
                cpu[tool]["full"].append(LAST_CPU[0])
            times[tool]["noop"].append(run(cmd, args.dir))
            cpu[tool]["noop"].append(LAST_CPU[0])
            flip_one(args.dir)
            times[tool]["one_changed"].append(run(cmd, args.dir))
            cpu[tool]["one_changed"].append(LAST_CPU[0])
        print(f"round {round_index + 1}/{args.rounds} done", file=sys.stderr)
    result = {"assets": args.assets, "edges": 2 * args.assets, "rounds": args.rounds, "load_average": os.getloadavg(), "tools": {}}
    for tool in tools:
        entry = {}
        for scenario, values in times[tool].items():
            base = times.get("ninja -j2", times[tool])[scenario]
            ratios = [value / ninja for value, ninja in zip(values, base)]
            cpu_values = cpu[tool][scenario]
            cpu_base = cpu.get("ninja -j2", cpu[tool])[scenario]
            cpu_ratios = [value / ninja for value, ninja in zip(cpu_values, cpu_base) if ninja > 0]
            entry[scenario] = {
                "cpu_median_ms": statistics.median(cpu_values) * 1e3,
                "cpu_ratio_to_ninja": statistics.median(cpu_ratios) if "ninja -j2" in cpu and cpu_ratios else None,
                "median_ms": statistics.median(values) * 1e3,
                "min_ms": min(values) * 1e3,
                "max_ms": max(values) * 1e3,
                "ratio_to_ninja": statistics.median(ratios) if "ninja -j2" in times else None,
            }
        entry["peak_rss_kib"] = max(PEAK_RSS.get(tools[tool][0], [0]) or [0])
        result["tools"][tool] = entry
    state_dir = os.path.join(args.dir, "build-out", ".sprig")
    if os.path.isdir(state_dir):
        result["sprig_files_bytes"] = {name: os.path.getsize(os.path.join(state_dir, name)) for name in sorted(os.listdir(state_dir))}
    text = json.dumps(result, indent=2)
    if args.json:
        with open(args.json, "w") as f:
            f.write(text + "\n")
    print(text)
    for tool, entry in result["tools"].items():
        cells = "  ".join(f"{s} {e['median_ms']:9.1f} ms (x{e['ratio_to_ninja'] or 0:.2f})"
                          for s, e in entry.items() if isinstance(e, dict))
        print(f"{tool:14s} {cells}")


if __name__ == "__main__":
    main()
