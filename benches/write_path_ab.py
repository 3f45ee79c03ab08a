#!/usr/bin/env python3
"""Two sprig binaries in the same rounds: a clean local build and a clean build filled from the
cache (every node downloaded) of the generated 1,000-field projects at 64 and 256 px.

  benches/write_path_ab.py DIR --before OLD_SPRIG --after NEW_SPRIG [--rounds 3] [--assets 1000]

Uses benches/remote_cache.py's project generator and nginx set-up; the cache is filled once by
the --before binary. Alternates which binary goes first in each round; prints medians of wall
and sprig's CPU (user + system) and the load.
"""
import argparse
import importlib.util
import os
import statistics

HERE = os.path.dirname(os.path.abspath(__file__))
spec = importlib.util.spec_from_file_location("remote_cache", os.path.join(HERE, "remote_cache.py"))
rc = importlib.util.module_from_spec(spec)
spec.loader.exec_module(rc)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("dir")
    parser.add_argument("--before", required=True)
    parser.add_argument("--after", required=True)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--assets", type=int, default=1000)
    parser.add_argument("--nginx", default="/usr/sbin/nginx")
    args = parser.parse_args()
    work = os.path.abspath(args.dir)
    os.makedirs(work, exist_ok=True)
    bins = {"before": os.path.abspath(args.before), "after": os.path.abspath(args.after)}
    port = rc.start_nginx(args.nginx, work)
    url = f"http://127.0.0.1:{port}"
    try:
        for size in (64, 256):
            sources = os.path.join(work, f"sources-{size}")
            if not os.path.exists(os.path.join(sources, "assets-src")):
                rc.generate(sources, args.assets, size)
            ci = os.path.join(work, "ci")
            rc.checkout(sources, ci)
            rc.timed([bins["before"], "build", "--all", "-C", ci, "--remote-cache", f"{url}/c{size}", "--remote-upload"], ci)
            times = {}
            for round_ in range(args.rounds):
                for name in ("before", "after") if round_ % 2 == 0 else ("after", "before"):
                    for mode in ("local", "cache"):
                        desk = os.path.join(work, "desk")
                        rc.checkout(sources, desk)
                        command = [bins[name], "build", "--all", "-C", desk]
                        if mode == "cache":
                            command += ["--remote-cache", f"{url}/c{size}"]
                        cpu = []
                        wall, line = rc.timed(command, desk, cpu, env={"SPRIG_REMOTE_COST_MODEL": "0"})
                        times.setdefault((name, mode), []).append((wall, cpu[0]))
                        print(f"{size} px round {round_} {name} {mode}: {wall:.3f} s, cpu {cpu[0]:.3f} s ({line})", flush=True)
            for mode in ("local", "cache"):
                for name in ("before", "after"):
                    runs = times[(name, mode)]
                    print(f"{size} px {mode} {name}: wall {statistics.median(r[0] for r in runs):.3f} s, "
                          f"cpu {statistics.median(r[1] for r in runs):.3f} s")
            print(f"{size} px load {os.getloadavg()}", flush=True)
    finally:
        rc.stop_nginx(work)


if __name__ == "__main__":
    main()
