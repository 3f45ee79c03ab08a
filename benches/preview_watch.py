#!/usr/bin/env python3
"""Save-to-preview under `sprig preview --watch`, beside today's loop (`sprig trace --preview`).

  benches/preview_watch.py DIR [--edits 9] [--sprig target/release/sprig] [--part fern-frond]
                           [--target fern] [--json OUT]

Copies the sample project into DIR, builds it, starts `sprig preview TARGET --watch -o DIR/out`
and, EDITS times, moves one point of the part's JSON trace by 0.25 px (alternately there and back)
and waits for the status.json generation that has redrawn the part and has nothing pending.
Measured: from the write to the first status.json showing the part's new overlay (`part`), and to
the last generation of that refresh (`all`: the plant's animation redrawn too), by polling every
2 ms, plus the phases sprig reports in status.json. Interleaved with each edit, the peer: the same
trace through `sprig trace PART --trace T --preview -o DIR/peer` (what an artist ran by hand
before). Reports medians and the ratio.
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


def status(out):
    try:
        with open(os.path.join(out, "status.json")) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def wait(out, done, limit=120.0):
    deadline = time.perf_counter() + limit
    while time.perf_counter() < deadline:
        current = status(out)
        if current and done(current):
            return current, time.perf_counter()
        time.sleep(0.002)
    sys.exit(f"gave up waiting; last status: {status(out)}")


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("dir")
    parser.add_argument("--edits", type=int, default=9)
    parser.add_argument("--sprig", default=os.path.join(REPO, "target", "release", "sprig"))
    parser.add_argument("--part", default="fern-frond")
    parser.add_argument("--target", default="fern")
    parser.add_argument("--json")
    args = parser.parse_args()
    sprig = os.path.abspath(args.sprig)
    root = os.path.abspath(args.dir)
    shutil.rmtree(root, ignore_errors=True)
    shutil.copytree(os.path.join(REPO, "assets-src"), os.path.join(root, "assets-src"))
    subprocess.run([sprig, "build", "-C", root, "--all"], check=True, stdout=subprocess.DEVNULL)
    out = os.path.join(root, "out")
    watcher = subprocess.Popen(
        [sprig, "preview", "-C", root, args.target, "--watch", "-o", out],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        for line in watcher.stderr:
            if "watching" in line:
                break
        trace_path = os.path.join(root, "assets-src", "plants", f"{args.part}.trace.json")
        painting = os.path.join(root, "assets-src", "plants", f"{args.part}.tga")
        original = open(trace_path).read()
        node = f"plant-part:{args.part}"
        rows = []
        for edit in range(args.edits):
            trace = json.loads(original)
            point = trace["branches"][0]["points"][-1]
            point[0] += 0.25 if edit % 2 == 0 else 0.0
            before = status(out)["generation"]
            text = json.dumps(trace)
            written = time.perf_counter()
            with open(trace_path + ".tmp", "w") as f:
                f.write(text)
            os.replace(trace_path + ".tmp", trace_path)
            part, part_at = wait(out, lambda s: s["generation"] > before and node in s["refreshed"])
            final, final_at = wait(out, lambda s: s["generation"] > before and node in s["refreshed"]
                                   and not s["pending"])
            peer_started = time.perf_counter()
            subprocess.run([sprig, "trace", painting, "--trace", trace_path, "--preview",
                            "-o", os.path.join(root, "peer")], check=True, stdout=subprocess.DEVNULL)
            peer = time.perf_counter() - peer_started
            rows.append({"part_ms": (part_at - written) * 1e3, "all_ms": (final_at - written) * 1e3,
                         "peer_ms": peer * 1e3, "timings": final["timings"]})
        median = lambda key: statistics.median(row[key] for row in rows)
        phases = {key: statistics.median(row["timings"][key] for row in rows) for key in rows[0]["timings"]}
        summary = {"edits": len(rows), "part_ms": median("part_ms"), "all_ms": median("all_ms"),
                   "peer_trace_preview_ms": median("peer_ms"),
                   "ratio_part_to_peer": statistics.median(r["part_ms"] / r["peer_ms"] for r in rows),
                   "phases_ms": phases, "load": os.getloadavg()}
        print(json.dumps(summary, indent=2))
        if args.json:
            with open(args.json, "w") as f:
                json.dump({"summary": summary, "rows": rows}, f, indent=2)
    finally:
        watcher.terminate()
        watcher.wait()


if __name__ == "__main__":
    main()
