#!/usr/bin/env python3
"""Replays hostile loads against an `ibps teach` server on this machine, and prints what it did.

    ibps teach --port 8080 --db /tmp/hostile.db &
    python3 examples/hostile_load.py --url http://127.0.0.1:8080

Three bounded attacks, one after the other; the script stops by itself (each phase has a fixed
number of connections or requests and a deadline):

1. slow-loris: opens --connections connections that each send half a request line and wait;
   meanwhile asks /api/health on a fresh connection, and reports how many connections the server
   refused (503), how many it closed, and when;
2. memory: creates sessions at the largest particles and restarts the server's caps allow, and
   reports the server's answers (a 422 naming the bound, never an out-of-memory crash); then posts
   --parallel judgments at once on the largest session it accepts and reports the statuses and times;
3. overflowing input: posts features of 1.8e308 and reports the status and that the session goes on.

Only a server on 127.0.0.1, ::1 or localhost is accepted: this is a test of your own server.
Python standard library only.
"""

import argparse
import http.client
import json
import socket
import sys
import threading
import time
import urllib.parse

LOCAL = {"127.0.0.1", "::1", "localhost"}


def request(host, port, method, path, body=None, secret=None, timeout=120):
    """One request on a fresh connection: (status, JSON or text, seconds)."""
    conn = http.client.HTTPConnection(host, port, timeout=timeout)
    headers = {"Content-Type": "application/json"} if body is not None else {}
    if secret:
        headers["X-Session-Secret"] = secret
    t0 = time.monotonic()
    try:
        conn.request(method, path, json.dumps(body) if body is not None else None, headers)
        r = conn.getresponse()
        raw = r.read().decode("utf-8", "replace")
        try:
            data = json.loads(raw)
        except ValueError:
            data = raw
        return r.status, data, time.monotonic() - t0
    except OSError as e:
        return None, str(e), time.monotonic() - t0
    finally:
        conn.close()


def slow_loris(host, port, n, hold):
    print(f"1. slow-loris: {n} connections with half a request line, held up to {hold} s")
    socks, refused, failed = [], 0, 0
    t0 = time.monotonic()
    for _ in range(n):
        try:
            s = socket.create_connection((host, port), timeout=5)
            s.sendall(b"GET /api/health HTTP/1.1\r\nHost: 127")
            socks.append(s)
        except OSError:
            failed += 1
    opened = time.monotonic() - t0
    status, _, took = request(host, port, "GET", "/api/health", timeout=10)
    print(f"   opened {len(socks)} in {opened:.1f} s ({failed} could not connect); "
          f"/api/health meanwhile: {status} in {took * 1000:.0f} ms")
    # Which connections the server answered at once (a refusal beyond its cap), and when it
    # closed the others.
    for s in socks:
        s.setblocking(False)
    closed_at, answered = {}, {}
    deadline = time.monotonic() + hold
    while len(closed_at) < len(socks) and time.monotonic() < deadline:
        for i, s in enumerate(socks):
            if i in closed_at:
                continue
            try:
                data = s.recv(4096)
            except BlockingIOError:
                continue
            except OSError:
                data = b""
            if data:
                answered[i] = answered.get(i, b"") + data
                if b"503" in answered[i].split(b"\r\n", 1)[0]:
                    refused += 1
                    closed_at[i] = time.monotonic() - t0
            else:
                closed_at[i] = time.monotonic() - t0
        time.sleep(0.05)
    for s in socks:
        s.close()
    still_open = len(socks) - len(closed_at)
    times = sorted(closed_at.values())
    if times:
        print(f"   refused with a 503: {refused}; closed by the server: {len(times)} "
              f"(the last after {times[-1]:.1f} s); still open after {hold} s: {still_open}")
    else:
        print(f"   the server closed none of them within {hold} s")
    status, _, took = request(host, port, "GET", "/api/health", timeout=10)
    print(f"   /api/health after: {status} in {took * 1000:.0f} ms")


def memory(host, port, parallel):
    print("2. memory: the largest sessions the caps allow")
    bodies = [
        {"particles": 100000, "restarts": 500, "thin": 1, "horizon": 60},
        {"particles": 100000, "restarts": 100, "thin": 1, "horizon": 60},
        {"particles": 40000, "restarts": 100, "thin": 1, "horizon": 60},
        {"particles": 10000, "restarts": 50, "thin": 50, "horizon": 60},
    ]
    accepted = None
    for settings in bodies:
        status, data, took = request(host, port, "POST", "/api/sessions", {"settings": settings, "seed": 1})
        what = data.get("error", "created") if isinstance(data, dict) else data
        print(f"   {settings['particles']} particles, {settings['restarts']} restarts: "
              f"{status} in {took:.1f} s: {str(what)[:140]}")
        if status == 201 and accepted is None:
            accepted = (data["id"], data["secret"], settings)
    if accepted is None:
        print("   no session accepted; nothing to post")
        return
    sid, secret, settings = accepted
    status, _, took = request(host, port, "POST", f"/api/sessions/{sid}/demonstrations", {"step": 0}, secret)
    print(f"   baseline on the {settings['particles']}-particle session: {status} in {took:.1f} s")
    # The same judgment from several clients at once: one is recorded, the others are out of turn
    # (409) or wait for the session's lock; none may crash the server.
    results = []

    def judge():
        results.append(request(host, port, "POST", f"/api/sessions/{sid}/demonstrations",
                               {"step": 1, "verdict": "better"}, secret))

    threads = [threading.Thread(target=judge) for _ in range(parallel)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    print("   " + ", ".join(f"{s} in {t:.1f} s" for s, _, t in results))
    status, _, took = request(host, port, "GET", "/api/health", timeout=10)
    print(f"   /api/health after: {status} in {took * 1000:.0f} ms")


def overflow(host, port):
    print("3. overflowing features")
    status, data, _ = request(host, port, "POST", "/api/sessions",
                              {"settings": {"particles": 300, "restarts": 5, "thin": 5, "horizon": 50}, "seed": 1})
    if status != 201:
        print(f"   could not create a session: {status} {data}")
        return
    sid, secret = data["id"], data["secret"]
    path = f"/api/sessions/{sid}/demonstrations"
    print("   step 0, zeros:", request(host, port, "POST", path, {"step": 0, "features": [0.0] * 25}, secret)[0])
    status, data, _ = request(host, port, "POST", path,
                              {"step": 1, "verdict": "better", "features": [1.7976931348623157e308] * 25}, secret)
    print(f"   step 1, 1.8e308: {status}: {data.get('error') if isinstance(data, dict) else data}")
    print("   retry with zeros:", request(host, port, "POST", path,
                                            {"step": 1, "verdict": "better", "features": [0.0] * 25}, secret)[0])
    print("   GET the session:", request(host, port, "GET", f"/api/sessions/{sid}", secret=secret)[0])


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--url", default="http://127.0.0.1:8080")
    p.add_argument("--connections", type=int, default=1500, help="slow-loris connections (at most 5000)")
    p.add_argument("--hold", type=float, default=30.0, help="seconds to watch them (at most 120)")
    p.add_argument("--parallel", type=int, default=6, help="simultaneous judgments (at most 16)")
    p.add_argument("--only", choices=["slowloris", "memory", "overflow"])
    a = p.parse_args()
    u = urllib.parse.urlparse(a.url)
    if u.hostname not in LOCAL:
        sys.exit(f"refusing {a.url}: this script only talks to a server on 127.0.0.1, ::1 or localhost")
    host, port = u.hostname, u.port or 80
    n, hold, parallel = min(a.connections, 5000), min(a.hold, 120.0), min(a.parallel, 16)
    status, data, _ = request(host, port, "GET", "/api/health", timeout=10)
    if status != 200:
        sys.exit(f"no ibps teach server at {a.url}: {status} {data}")
    if a.only in (None, "slowloris"):
        slow_loris(host, port, n, hold)
    if a.only in (None, "memory"):
        memory(host, port, parallel)
    if a.only in (None, "overflow"):
        overflow(host, port)


if __name__ == "__main__":
    main()
