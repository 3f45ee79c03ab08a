#!/usr/bin/env python3
"""What a CI build with --remote-upload sends: a cold fill, then a second fill after the action
entries were evicted (the blobs kept), counted in nginx's access log by method and key space.

  benches/remote_cache_fill.py DIR [--sprig target/debug/sprig] [--vs OTHER_BINARY]
                                   [--assets 1000] [--size 64] [--rounds 2]

Uses benches/remote_cache.py's project generator and nginx set-up; each binary gets its own
server per round, the binaries alternate. Everything stays under DIR.
"""
import argparse
import collections
import os
import shutil
import time

import remote_cache as rc


def fill(sprig, source, work, server, url, evict):
    ci = os.path.join(work, "ci")
    rc.checkout(source, ci)
    if evict:
        shutil.rmtree(os.path.join(server, "store", "bench", "ac"))
    before = rc.access_lines(server)
    elapsed, _ = rc.timed([sprig, "build", "--all", "-C", ci, "--remote-cache", url, "--remote-upload"], ci)
    time.sleep(0.3)  # nginx logs a request just after answering it
    with open(os.path.join(server, "access.log")) as f:
        lines = f.readlines()[before:]
    kinds = collections.Counter(
        line.split('"')[1].split()[0] + (" cas" if "/cas/" in line else " ac") for line in lines)
    return elapsed, len(lines), dict(sorted(kinds.items()))


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("dir")
    parser.add_argument("--sprig", default=os.path.join(rc.REPO, "target", "debug", "sprig"))
    parser.add_argument("--vs", help="a second sprig binary, timed in the same rounds")
    parser.add_argument("--assets", type=int, default=1000)
    parser.add_argument("--size", type=int, default=64)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--nginx", default=shutil.which("nginx") or "/usr/sbin/nginx")
    args = parser.parse_args()
    work = os.path.abspath(args.dir)
    shutil.rmtree(work, ignore_errors=True)
    os.makedirs(work)
    source = os.path.join(work, "src")
    rc.generate(source, args.assets, args.size)
    binaries = [os.path.abspath(args.sprig)] + ([os.path.abspath(args.vs)] if args.vs else [])
    for round_ in range(args.rounds):
        for index, sprig in enumerate(binaries):
            server = os.path.join(work, f"nginx-{index}-{round_}")
            os.makedirs(server)
            url = f"http://127.0.0.1:{rc.start_nginx(args.nginx, server)}/bench"
            try:
                for phase, evict in (("cold", False), ("again", True)):
                    elapsed, count, kinds = fill(sprig, source, work, server, url, evict)
                    print(f"{sprig} round {round_} {phase}: {elapsed:.2f} s, {count} requests {kinds}, "
                          f"load {os.getloadavg()[0]:.1f}", flush=True)
            finally:
                rc.stop_nginx(server)


if __name__ == "__main__":
    main()
