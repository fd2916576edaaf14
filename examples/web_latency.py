#!/usr/bin/env python3
"""Measures `ibps teach`'s latency after a judgment on an uploaded grid world (standard library only).

Generates an N x N grid world with `ibps mdp grid --grid N --tiles K` (an `ibps-mdp/1` file and
its true utility), starts `ibps teach` on a free loopback port with a fresh database, uploads the
MDP as a session's environment, and plays a simulated expert who answers at once: "better" when
the new demonstration's features score higher than the best one's under the true utility,
"worse" otherwise. Each line is one judgment: the wall time of the whole POST (posterior update,
durable commit, the choice of the next policy, its rendition, the JSON view) as the client sees
it, the server's own `server_ms`, the update and selection times it reports (computed in the
background when speculating), whether the update rejuvenated the particles and whether the
server only installed a speculated result. At the end: p50/p90/max over the judgments, the server's peak
resident memory (VmHWM in /proc/PID/status, Linux) and the load average.

    cargo build --release -p ibps-cli
    python3 examples/web_latency.py --ibps target/release/ibps --grid 100 --judgments 12

By default the server runs with `--no-speculation` (the verdict comes at once, everything is
computed after it); `--think-ms T` lets the server speculate while the "expert" waits T ms.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request


def call(base, method, path, body=None, secret=None, timeout=600):
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(base + path, data=data, method=method)
    if data is not None:
        req.add_header("Content-Type", "application/json")
    if secret:
        req.add_header("X-Session-Secret", secret)
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return json.loads(r.read() or b"null")
    except urllib.error.HTTPError as e:
        raise SystemExit(f"{method} {path}: HTTP {e.code}: {e.read()[:500]!r}")


def vm(pid, key):
    """A field of /proc/PID/status in MiB (None where there is no /proc)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith(key + ":"):
                    return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


def quantile(v, p):
    v = sorted(v)
    return v[round((len(v) - 1) * p)]


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ibps", default="ibps", help="the ibps binary (default: ibps on PATH)")
    p.add_argument("--grid", type=int, default=50, help="side N of the N x N grid world")
    p.add_argument("--tiles", type=int, default=5, help="K x K tiling into features (D = K^2)")
    p.add_argument("--particles", type=int, default=2000)
    p.add_argument("--judgments", type=int, default=12)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--think-ms", type=int, default=0, help="wait before each verdict; > 0 turns speculation on")
    a = p.parse_args()

    tmp = tempfile.mkdtemp(prefix="ibps-web-latency-")
    mdp_path, w_path = os.path.join(tmp, "grid.json"), os.path.join(tmp, "utility.json")
    subprocess.run(
        [a.ibps, "mdp", "grid", "--grid", str(a.grid), "--tiles", str(a.tiles), "--out", mdp_path, "--utility-out", w_path],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    with open(mdp_path) as f:
        mdp = json.load(f)
    with open(w_path) as f:
        w = json.load(f)
    w = w["weights"]  # ibps-utility/1: the weights over the features
    size_mb = os.path.getsize(mdp_path) / 1e6

    cmd = [a.ibps, "teach", "--port", "0", "--db", os.path.join(tmp, "latency.db")]
    if a.think_ms == 0:
        cmd.append("--no-speculation")
    server = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        base = None
        for line in server.stdout:
            if "serving http://" in line:
                base = line.split("serving ")[1].split()[0].split("#")[0].rstrip("/") + "/api"
                break
        if base is None:
            raise SystemExit("ibps teach did not start")
        # Keep draining the server's output so that it never blocks on a full pipe.
        import threading

        threading.Thread(target=lambda: [None for _ in server.stdout], daemon=True).start()
        rss_idle = vm(server.pid, "VmRSS")

        t0 = time.perf_counter()
        created = call(
            base,
            "POST",
            "/sessions",
            {"name": f"latency {a.grid}x{a.grid}", "environment": {"kind": "mdp", "mdp": mdp}, "settings": {"particles": a.particles}, "seed": a.seed},
        )
        create_ms = (time.perf_counter() - t0) * 1e3
        sid, secret = created["id"], created["secret"]
        path = f"/sessions/{sid}/demonstrations"
        t0 = time.perf_counter()
        view = call(base, "POST", path, {"step": 0}, secret)["session"]
        first_ms = (time.perf_counter() - t0) * 1e3
        best_u = call(base, "GET", f"/sessions/{sid}/export?format=json", secret=secret)["demonstrations"][0]["features"]
        settings = created["session"]["settings"]
        print(
            f"{a.grid}x{a.grid} grid = {mdp['num_states']} states, {a.tiles}x{a.tiles} tiles (D = {len(w)}), "
            f"upload {size_mb:.1f} MB; particles {settings['particles']}, restarts {settings['restarts']}, "
            f"horizon {settings['horizon']}, thin {settings['thin']}; "
            f"{'speculating, think ' + str(a.think_ms) + ' ms' if a.think_ms else 'no speculation'}"
        )
        print(f"create session {create_ms:.0f} ms; baseline -> first demonstration {first_ms:.0f} ms")
        print(f"{'t':>3} {'verdict':>7} {'client_ms':>10} {'server_ms':>10} {'update_ms':>10} {'select_ms':>10} rejuvenated speculated")
        times, rejuvenating = [], []
        for t in range(1, a.judgments + 1):
            u = view["next"]["features"]
            better = sum(x * y for x, y in zip(w, u)) > sum(x * y for x, y in zip(w, best_u))
            verdict = "better" if better else "worse"
            if a.think_ms:
                time.sleep(a.think_ms / 1e3)
            t0 = time.perf_counter()
            r = call(base, "POST", path, {"step": t, "verdict": verdict}, secret)
            ms = (time.perf_counter() - t0) * 1e3
            view = r["session"]
            if better:
                best_u = u
            b = view["belief"]
            rejuv = bool((b.get("last_update") or {}).get("rejuvenated", False))
            print(
                f"{t:>3} {verdict:>7} {ms:>10.1f} {r['recorded']['server_ms']:>10.1f} "
                f"{b.get('update_ms') or 0:>10.1f} {view['next'].get('select_ms') or 0:>10.1f} {rejuv!s:>11} {r['recorded'].get('speculated')}"
            )
            (rejuvenating if rejuv else times).append(ms)
        for name, v in (("judgment -> next demonstration, no rejuvenation", times), ("with a rejuvenation", rejuvenating)):
            if v:
                print(f"{name}: n {len(v)}, p50 {quantile(v, 0.5):.0f} ms, p90 {quantile(v, 0.9):.0f} ms, max {max(v):.0f} ms")
            else:
                print(f"{name}: none")
        allv = times + rejuvenating
        print(f"all judgments: n {len(allv)}, p50 {quantile(allv, 0.5):.0f} ms, p90 {quantile(allv, 0.9):.0f} ms, max {max(allv):.0f} ms")
        hwm = vm(server.pid, "VmHWM")
        if hwm is not None:
            print(f"server memory: {rss_idle:.0f} MiB resident at start, peak {hwm:.0f} MiB (VmHWM)")
        print("load average: " + " ".join(f"{x:.2f}" for x in os.getloadavg()))
    finally:
        server.terminate()
        server.wait(timeout=30)
    return 0


if __name__ == "__main__":
    sys.exit(main())
