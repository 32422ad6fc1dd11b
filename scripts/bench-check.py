#!/usr/bin/env python3
"""Times `gonio check` and Radiance's `checkBSDF` on the same files, side by side, in one run.

  scripts/bench-check.py [--runs N] [FILE ...]      (default: the largest XML fixture)

Prints a Markdown table (mean, standard deviation and minimum wall time over N runs, and peak
resident memory from /usr/bin/time) ready for docs/BENCHMARKS.md. Needs a release build
(`cargo build --release -p gonio`) and the oracle (`scripts/install-oracles.sh`).
"""
import argparse
import os
import platform
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def radiance():
    import pyradiance

    base = os.path.dirname(pyradiance.__file__)
    return os.path.join(base, "bin", "checkBSDF"), os.path.join(base, "lib")


def measure(cmd, env, runs):
    subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # warm the cache
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        times.append(time.perf_counter() - t0)
    rss = None
    if os.path.exists("/usr/bin/time"):
        p = subprocess.run(["/usr/bin/time", "-f", "%M"] + cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        rss = int(p.stderr.strip().splitlines()[-1])
    return times, rss


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("files", nargs="*")
    a = ap.parse_args()
    files = a.files or [os.path.join(ROOT, "tests", "fixtures", "xml", "klems_aniso_high.xml")]
    gonio = os.path.join(ROOT, "target", "release", "gonio")
    if not os.access(gonio, os.X_OK):
        sys.exit("build first: cargo build --release -p gonio")
    check_bsdf, libdir = radiance()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores; {a.runs} runs each, after one warm-up run\n")
    print("| file | tool | mean ms | sd ms | min ms | peak RSS MiB |")
    print("|---|---|---:|---:|---:|---:|")
    for f in files:
        f = os.path.abspath(f)
        env = dict(os.environ, RAYPATH=os.pathsep.join([os.path.dirname(f), libdir]))
        for name, cmd in [("gonio check", [gonio, "check", f]), ("gonio check --json", [gonio, "check", "--json", f]), ("checkBSDF", [check_bsdf, f])]:
            times, rss = measure(cmd, env, a.runs)
            ms = [t * 1e3 for t in times]
            print(
                f"| {os.path.basename(f)} | {name} | {statistics.mean(ms):.1f} | {statistics.stdev(ms):.1f} | {min(ms):.1f} | "
                f"{'-' if rss is None else f'{rss / 1024:.1f}'} |"
            )


if __name__ == "__main__":
    main()
