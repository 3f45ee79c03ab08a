#!/usr/bin/env python3
"""A clean checkout filled from a remote cache against converting it locally, in the same rounds.

  benches/remote_cache.py DIR [--sprig target/debug/sprig] [--assets 1000] [--rounds 3]
                              [--size 64] [--no-samples] [--nginx /usr/sbin/nginx] [--json OUT]
                              [--compare-plain] [--no-cost-model]
                              [--rtt 1,5,20 [--remote-jobs 16,2] [--proxy BINARY] [--vs OTHER_SPRIG]]

Two projects: the repository's sample assets (assets-src/), and a generated one of N distance
fields (disc masks of --size pixels square, 64 by default, with a spread of 4 and the tga and dds formats). nginx with WebDAV runs
on a free loopback port under DIR (docs/remote-cache.md). One CI build with --remote-upload fills
the cache; then each round times, in turn: a clean checkout converted locally (no cache), a
clean checkout downloaded from the cache, and the warm no-op after the download, whose nginx
access-log lines are counted (it must make none). Reports medians, the per-round ratio, sprig's own
CPU time (user + system; the server's is not in it), and the load. Everything stays under DIR.

With --rtt, the downloads go through the tests' latency proxy (examples/latency_proxy.rs, built
with `cargo build --profile test --example latency_proxy`) in front of nginx, one per download, at
each round trip given (milliseconds; each direction is delayed by half), once per --remote-jobs
value; the proxy reports the most connections open at once (the requests in flight). --vs times
another sprig binary's download (without --remote-jobs, e.g. main before it) in the same rounds.
"""
import argparse
import json
import os
import resource
import shutil
import socket
import statistics
import struct
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)


def disc_tga(size, cx, cy, radius):
    header = bytes([0, 0, 3, 0, 0, 0, 0, 0, 0, 0, 0, 0]) + struct.pack("<HH", size, size) + bytes([8, 0x20])
    pixels = bytearray()
    for y in range(size):
        for x in range(size):
            dx, dy = x + 0.5 - cx, y + 0.5 - cy
            pixels.append(255 if dx * dx + dy * dy <= radius * radius else 0)
    return header + bytes(pixels)


def generate(folder, count, size):
    src = os.path.join(folder, "assets-src")
    os.makedirs(os.path.join(src, "masks"), exist_ok=True)
    lines = ['[defaults.sdf]\nformats = ["tga", "dds"]\nspread = 4\n']
    for index in range(count):
        name = f"m{index:04d}"
        with open(os.path.join(src, "masks", name + ".tga"), "wb") as f:
            scale = size / 64
            f.write(disc_tga(size, (20 + index % 23) * scale, (18 + (index * 7) % 29) * scale, (6 + index % 13) * scale))
        lines.append(f'[sdf.{name}]\nsource = "masks/{name}.tga"\n')
    with open(os.path.join(src, "sprig.toml"), "w") as f:
        f.write("\n".join(lines))


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_nginx(binary, folder):
    os.makedirs(os.path.join(folder, "store"), exist_ok=True)
    port = free_port()
    user = "user root;" if os.geteuid() == 0 else ""
    d = folder
    config = f"""{user} worker_processes 1; daemon on; pid {d}/nginx.pid; error_log {d}/error.log;
events {{ worker_connections 256; }}
http {{ access_log {d}/access.log; client_body_temp_path {d}/body; proxy_temp_path {d}/proxy;
  fastcgi_temp_path {d}/fastcgi; uwsgi_temp_path {d}/uwsgi; scgi_temp_path {d}/scgi;
  client_max_body_size 512m;
  server {{ listen 127.0.0.1:{port}; root {d}/store;
    location / {{ dav_methods PUT DELETE; create_full_put_path on; dav_access user:rw group:r all:r; }} }} }}
"""
    with open(os.path.join(folder, "nginx.conf"), "w") as f:
        f.write(config)
    subprocess.run([binary, "-c", f"{d}/nginx.conf", "-p", d, "-e", f"{d}/error.log"], check=True)
    time.sleep(0.3)
    return port


def stop_nginx(folder):
    with open(os.path.join(folder, "nginx.pid")) as f:
        os.kill(int(f.read().strip()), 15)


def child_cpu():
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def timed(cmd, cwd, cpu=None, env=None):
    """Wall seconds and the summary line; appends sprig's own CPU seconds (user + system, not the
    server's) to `cpu` when given. `env`: variables added to the environment."""
    cpu_before = child_cpu()
    started = time.perf_counter()
    out = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, env={**os.environ, **(env or {})})
    elapsed = time.perf_counter() - started
    if out.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed:\n{out.stdout}\n{out.stderr}")
    if cpu is not None:
        cpu.append(child_cpu() - cpu_before)
    return elapsed, out.stdout.strip().splitlines()[-1]


def checkout(sources, into):
    shutil.rmtree(into, ignore_errors=True)
    shutil.copytree(os.path.join(sources, "assets-src"), os.path.join(into, "assets-src"))


def access_lines(folder):
    try:
        with open(os.path.join(folder, "access.log")) as f:
            return sum(1 for _ in f)
    except FileNotFoundError:
        return 0


def measure(name, sources, work, sprig, url, server, rounds, desk_env=None, compare_plain=False):
    """`compare_plain`: also fill a second instance of the cache with entries that inline nothing
    (SPRIG_REMOTE_INLINE_BYTES=0, the format before inlining) and time a desk from it in each
    round, right after the desk from the inlining cache."""
    ci = os.path.join(work, name + "-ci")
    caches = [("cache", url, {})]
    if compare_plain:
        caches.append(("plain", url + "-plain", {"SPRIG_REMOTE_INLINE_BYTES": "0"}))
    fills = {}
    for label, cache_url, ci_env in caches:
        checkout(sources, ci)
        fill, line = timed([sprig, "build", "--all", "-C", ci, "--remote-cache", cache_url, "--remote-upload"], ci,
                           env=ci_env)
        fills[label] = fill
        print(f"{name}: CI build with upload ({label}) {fill:.2f} s ({line})", flush=True)
    local, cpu_local, no_op_requests = [], [], []
    remote = {label: [] for label, _, _ in caches}
    cpu_remote = {label: [] for label, _, _ in caches}
    for round_ in range(rounds):
        desk = os.path.join(work, name + "-desk")
        checkout(sources, desk)
        t_local, line_local = timed([sprig, "build", "--all", "-C", desk], desk, cpu_local)
        local.append(t_local)
        text = f"  round {round_}: local {t_local:.3f} s, cpu {cpu_local[-1]:.3f} s ({line_local})"
        for label, cache_url, _ in caches:
            checkout(sources, desk)
            t_remote, line_remote = timed([sprig, "build", "--all", "-C", desk, "--remote-cache", cache_url], desk,
                                          cpu_remote[label], env=desk_env)
            remote[label].append(t_remote)
            text += f"; {label} {t_remote:.3f} s, cpu {cpu_remote[label][-1]:.3f} s ({line_remote})"
            if label == "cache":
                before = access_lines(server)
                _, line_no_op = timed([sprig, "build", "--all", "-C", desk, "--remote-cache", cache_url], desk)
                no_op_requests.append(access_lines(server) - before)
                text += f"; no-op: {line_no_op}, {no_op_requests[-1]} requests"
        print(text, flush=True)
    result = {"local_median_s": statistics.median(local), "cpu_local_median_s": statistics.median(cpu_local),
              "no_op_requests": no_op_requests, "ci_fill_s": fills}
    for label, _, _ in caches:
        ratios = [a / b for a, b in zip(local, remote[label])]
        result[label] = {"median_s": statistics.median(remote[label]), "ratio_median": statistics.median(ratios),
                         "cpu_median_s": statistics.median(cpu_remote[label])}
        print(f"{name}: local {result['local_median_s']:.3f} s, from {label} {result[label]['median_s']:.3f} s, "
              f"x{result[label]['ratio_median']:.2f} (by round: {', '.join(f'{r:.2f}' for r in ratios)}); sprig's "
              f"CPU: local {result['cpu_local_median_s']:.3f} s, from {label} {result[label]['cpu_median_s']:.3f} s",
              flush=True)
    return result


def start_proxy(binary, upstream, rtt_ms, log):
    proxy = subprocess.Popen([binary, str(upstream), str(rtt_ms / 2)], stdout=subprocess.PIPE,
                             stderr=open(log, "w"), text=True)
    port = int(proxy.stdout.readline())
    return proxy, port


def stop_proxy(proxy, log):
    time.sleep(0.25)
    proxy.terminate()
    proxy.wait()
    with open(log) as f:
        lines = [line for line in f.read().splitlines() if "connections" in line]
    # "latency_proxy: N connections, at most P at once"
    words = lines[-1].split() if lines else ["", "0", "", "", "", "0"]
    return int(words[1]), int(words[5])


def measure_rtt(name, sources, work, sprig, port, server, rounds, rtts, remote_jobs, proxy_binary, vs):
    """Per round: a local conversion, then a download through the proxy at each RTT and jobs."""
    ci = os.path.join(work, name + "-ci")
    checkout(sources, ci)
    url = f"http://127.0.0.1:{port}/bench"
    fill, line = timed([sprig, "build", "--all", "-C", ci, "--remote-cache", url, "--remote-upload"], ci)
    print(f"{name}: CI build with upload (no proxy) {fill:.2f} s ({line})", flush=True)
    local, cpu_local = [], []
    cache = {(rtt, jobs): [] for rtt in rtts for jobs in remote_jobs + (["vs"] if vs else [])}
    peaks = {key: [] for key in cache}
    cpus = {key: [] for key in cache}
    lines = {key: [] for key in cache}
    log = os.path.join(work, "proxy.log")
    for round_ in range(rounds):
        desk = os.path.join(work, name + "-desk")
        checkout(sources, desk)
        t_local, line_local = timed([sprig, "build", "--all", "-C", desk], desk, cpu_local)
        local.append(t_local)
        print(f"  round {round_}: local {t_local:.3f} s ({line_local})", flush=True)
        for rtt in rtts:
            for jobs in remote_jobs + (["vs"] if vs else []):
                proxy, proxy_port = start_proxy(proxy_binary, port, rtt, log)
                checkout(sources, desk)
                binary, extra = (vs, []) if jobs == "vs" else (sprig, ["--remote-jobs", str(jobs)])
                t, line_cache = timed([binary, "build", "--all", "-C", desk, *extra,
                                       "--remote-cache", f"http://127.0.0.1:{proxy_port}/bench"], desk,
                                      cpus[(rtt, jobs)])
                connections, peak = stop_proxy(proxy, log)
                cache[(rtt, jobs)].append(t)
                peaks[(rtt, jobs)].append(peak)
                lines[(rtt, jobs)].append(line_cache)
                print(f"    rtt {rtt} ms, --remote-jobs {jobs}: {t:.3f} s, cpu {cpus[(rtt, jobs)][-1]:.3f} s "
                      f"({line_cache}); {connections} connections, "
                      f"at most {peak} at once", flush=True)
    result = {"local_median_s": statistics.median(local), "cpu_local_median_s": statistics.median(cpu_local),
              "ci_fill_s": fill, "cache": {}}
    for (rtt, jobs), times in cache.items():
        ratios = [a / b for a, b in zip(local, times)]
        entry = {"rtt_ms": rtt, "remote_jobs": jobs, "cache_median_s": statistics.median(times),
                 "ratio_median": statistics.median(ratios), "peak_connections": max(peaks[(rtt, jobs)]),
                 "summaries": lines[(rtt, jobs)], "cpu_median_s": statistics.median(cpus[(rtt, jobs)])}
        result["cache"][f"{rtt}ms-j{jobs}"] = entry
        print(f"{name}: rtt {rtt} ms, --remote-jobs {jobs}: local {result['local_median_s']:.3f} s, from cache "
              f"{entry['cache_median_s']:.3f} s, x{entry['ratio_median']:.2f} (by round: "
              f"{', '.join(f'{r:.2f}' for r in ratios)}); at most {entry['peak_connections']} connections; sprig's CPU "
              f"local {result['cpu_local_median_s']:.3f} s, from cache {entry['cpu_median_s']:.3f} s",
              flush=True)
    return result


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("dir")
    parser.add_argument("--sprig", default=os.path.join(REPO, "target", "debug", "sprig"))
    parser.add_argument("--assets", type=int, default=1000)
    parser.add_argument("--size", type=int, default=64, help="mask width and height")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--no-samples", action="store_true")
    parser.add_argument("--nginx", default=shutil.which("nginx") or "/usr/sbin/nginx")
    parser.add_argument("--json")
    parser.add_argument("--compare-plain", action="store_true",
                        help="also time desks from entries that inline nothing (the format before inlining)")
    parser.add_argument("--no-cost-model", action="store_true", help="desks ask the cache for every node")
    parser.add_argument("--rtt", help="round trips in ms, comma-separated: downloads through the latency proxy")
    parser.add_argument("--remote-jobs", default="16", help="comma-separated --remote-jobs values (with --rtt)")
    parser.add_argument("--vs", help="another sprig binary whose download is timed in the same rounds (with --rtt)")
    parser.add_argument("--proxy", default=os.path.join(REPO, "target", "debug", "examples", "latency_proxy"))
    args = parser.parse_args()
    work = os.path.abspath(args.dir)
    os.makedirs(work, exist_ok=True)
    sprig = os.path.abspath(args.sprig)
    server = os.path.join(work, "nginx")
    shutil.rmtree(server, ignore_errors=True)
    os.makedirs(server)
    port = start_nginx(args.nginx, server)
    url = f"http://127.0.0.1:{port}/bench"
    results = {"load_before": os.getloadavg()}
    desk_env = {"SPRIG_REMOTE_COST_MODEL": "0"} if args.no_cost_model else {}

    def run(name, sources):
        if args.rtt:
            rtts = [float(value) for value in args.rtt.split(",")]
            jobs = [int(value) for value in args.remote_jobs.split(",")]
            return measure_rtt(name, sources, work, sprig, port, server, args.rounds, rtts, jobs,
                               os.path.abspath(args.proxy), args.vs and os.path.abspath(args.vs))
        return measure(name, sources, work, sprig, url, server, args.rounds, desk_env, args.compare_plain)

    try:
        if not args.no_samples:
            results["samples"] = run("samples", REPO)
        generated = os.path.join(work, "generated-src")
        shutil.rmtree(generated, ignore_errors=True)
        generate(generated, args.assets, args.size)
        name = f"generated-{args.assets}x{args.size}px"
        results[name] = run(name, generated)
    finally:
        stop_nginx(server)
    results["load_after"] = os.getloadavg()
    print(f"load before {results['load_before']}, after {results['load_after']}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
