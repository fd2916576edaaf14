#!/usr/bin/env python3
"""Measures `ibps teach`'s latency on a pool session (standard library only).

Starts `ibps teach` on a free loopback port with a fresh database, creates a pool session of N
random candidates of D features in [0, 1] (seeded), and plays a simulated expert who answers at
once: "better" when the new candidate scores higher than the best one so far under a random true
utility w*, "worse" otherwise. Prints the wall time of creating the session, of each verdict's
POST as the client sees it (posterior update, durable commit, the next selection, the JSON view),
of appending 100 candidates and of GET /best; the cosine of the posterior mean and w*; and the
server's peak resident memory (VmHWM in /proc/PID/status, Linux).

    cargo build -p ibps-cli
    python3 examples/pool_latency.py --ibps target/debug/ibps --n 2000 --d 4 --particles 2000
"""

import argparse
import json
import os
import random
import subprocess
import tempfile
import time
import urllib.request


def call(base, method, path, body=None, secret=None):
    """One JSON request; returns the answer and its wall time in ms."""
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(base + path, data=data, method=method)
    if data is not None:
        req.add_header("Content-Type", "application/json")
    if secret:
        req.add_header("X-Session-Secret", secret)
    t = time.perf_counter()
    with urllib.request.urlopen(req, timeout=300) as r:
        out = json.loads(r.read() or b"null")
    return out, (time.perf_counter() - t) * 1e3


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ibps", default="target/debug/ibps")
    p.add_argument("--n", type=int, default=2000)
    p.add_argument("--d", type=int, default=4)
    p.add_argument("--particles", type=int, default=2000)
    p.add_argument("--judgments", type=int, default=30)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    rng = random.Random(a.seed)
    work = tempfile.mkdtemp()
    server = subprocess.Popen([a.ibps, "teach", "--port", "0", "--db", os.path.join(work, "t.db")],
                              stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        line = server.stdout.readline()
        base = line.split("serving ")[1].split()[0].split("#")[0].rstrip("/") + "/api"
        pool = {"format": "ibps-pool/1", "features": [[rng.random() for _ in range(a.d)] for _ in range(a.n)]}
        w = [rng.gauss(0, 1) for _ in range(a.d)]
        score = lambda f: sum(x * y for x, y in zip(w, f))
        settings = {"particles": a.particles, "thin": 50, "restarts": 20}
        body = {"environment": {"kind": "pool", "pool": pool}, "settings": settings, "seed": a.seed}
        created, ms = call(base, "POST", "/sessions", body)
        sid, secret = created["id"], created["secret"]
        print(f"N = {a.n}, D = {a.d}, {a.particles} particles: created in {ms:.0f} ms")
        best, times = None, []
        for _ in range(a.judgments + 1):
            nxt, _ = call(base, "GET", f"/sessions/{sid}/next", secret=secret)
            c = nxt["candidate"]
            verdict = None if best is None else ("better" if score(c["features"]) > score(best["features"]) else "worse")
            post = {"step": nxt["step"], "verdict": verdict, "candidate": c["index"]}
            _, ms = call(base, "POST", f"/sessions/{sid}/demonstrations", post, secret)
            if verdict is not None:
                times.append(ms)
            if verdict in (None, "better"):
                best = c
        times.sort()
        print(f"{len(times)} verdicts: median {times[len(times) // 2]:.0f} ms, max {times[-1]:.0f} ms")
        rows = [[rng.random() for _ in range(a.d)] for _ in range(100)]
        _, ms = call(base, "POST", f"/sessions/{sid}/candidates", {"features": rows}, secret)
        print(f"appending 100 candidates: {ms:.0f} ms")
        answer, ms = call(base, "GET", f"/sessions/{sid}/best", secret=secret)
        m = answer["posterior_mean"]
        cos = sum(x * y for x, y in zip(m, w)) / (sum(x * x for x in m) * sum(x * x for x in w)) ** 0.5
        print(f"GET /best: {ms:.0f} ms; cos(posterior mean, w*) = {cos:.3f}")
        with open(f"/proc/{server.pid}/status") as f:
            hwm = next(l for l in f if l.startswith("VmHWM")).split()[1]
        print(f"server peak resident memory: {int(hwm) / 1024:.0f} MiB")
    finally:
        server.terminate()
        server.wait()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
