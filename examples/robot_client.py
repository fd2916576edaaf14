#!/usr/bin/env python3
"""Plays the robot's side of `ibps teach` over its HTTP API (Python standard library only).

The robot creates a session for its model (the paper's grid world), then loops: ask the server
which policy to demonstrate, run it in its own simulator (here a small grid-world simulation
standing in for the real robot), post the visited states with the expert's verdict against the
best demonstration so far, and finally fetch the learned policy.

The expert is either you at the terminal (--ask: answer b, w or c) or, by default, a scripted
expert who prefers demonstrations that end nearer the upper-right corner.

With --choose K the robot shows K new demonstrations at once after the first, and the expert
names the best of them and the best so far (GET/POST /api/sessions/{id}/choice): the scripted
expert names the new one of highest score if it beats the best so far, else "kept".

With --pool FILE (an ibps-pool/1 JSON document) the robot teaches over a pool of candidate
behaviours instead: it asks which candidate to show, shows it (here: prints it), posts the
verdict naming the candidate, appends two new candidates half-way (a robot that keeps exploring)
and finally fetches the best candidate and the weight the learner gives each feature. The
scripted expert then prefers the candidate of larger <w, u> for the weights of --prefer.

    ibps teach --port 8080 &
    python3 examples/robot_client.py --url http://127.0.0.1:8080 --judgments 10
    python3 examples/robot_client.py --url http://127.0.0.1:8080 --judgments 10 --choose 3
    python3 examples/robot_client.py --url http://127.0.0.1:8080 --pool pool.json --prefer 1,-1,0.5
"""

import argparse
import json
import random
import sys
import urllib.error
import urllib.request

ROWS = COLS = 5
GOAL = 4  # upper-right cell, unknown to the learner


def call(base, method, path, body=None, secret=None, token=None):
    """One JSON request; raises SystemExit with the server's message on an error status."""
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(base + path, data=data, method=method)
    if data is not None:
        req.add_header("Content-Type", "application/json")
    if secret:
        req.add_header("X-Session-Secret", secret)
    if token:
        req.add_header("Authorization", "Bearer " + token)
    try:
        with urllib.request.urlopen(req, timeout=60) as r:
            return json.loads(r.read() or b"null")
    except urllib.error.HTTPError as e:
        raise SystemExit(f"{method} {path}: HTTP {e.code}: {json.loads(e.read()).get('error')}")


def step(s, a, rng):
    """The grid world's dynamics: a move succeeds with probability 1/2; walls stop it."""
    r, c = divmod(s, COLS)
    target = {0: (r - 1, c), 1: (r + 1, c), 2: (r, c - 1), 3: (r, c + 1)}.get(a)
    if target is None or not (0 <= target[0] < ROWS and 0 <= target[1] < COLS):
        return s
    return target[0] * COLS + target[1] if rng.random() < 0.5 else s


def demonstrate(behaviour, horizon, rng):
    """Runs the behaviour on the "robot" and returns the visited states."""
    s, states = 12, [12]
    for _ in range(horizon - 1):
        a = rng.randrange(5) if behaviour["kind"] == "uniform_random" else behaviour["actions"][s]
        s = step(s, a, rng)
        states.append(s)
    return states


def score(states):
    """The scripted expert's taste: time spent near the goal."""
    return sum(0.5 ** (abs(s // COLS - GOAL // COLS) + abs(s % COLS - GOAL % COLS)) for s in states)


def describe(c):
    """A pool candidate in one line: index, id, media and features."""
    media = c.get("media")
    shown = "" if media is None else f" media {media}" if isinstance(media, str) else f" path of {len(media)} positions"
    ident = f" ({c['id']})" if "id" in c else ""
    return f"candidate {c['index']}{ident}{shown} features {[round(x, 3) for x in c['features']]}"


def teach_pool(a, base):
    """The robot's loop over a pool: ask, show, judge, append half-way, get the answer."""
    with open(a.pool) as f:
        pool = json.load(f)
    dim = len(pool["features"][0])
    prefer = [float(x) for x in a.prefer.split(",")] if a.prefer else [1.0] * dim
    if len(prefer) != dim:
        raise SystemExit(f"--prefer has {len(prefer)} weights, the pool's candidates have {dim} features")
    utility = lambda c: sum(w * x for w, x in zip(prefer, c["features"]))
    settings = {"particles": a.particles, "thin": 20, "restarts": 20}
    body = {"name": "robot_client.py", "environment": {"kind": "pool", "pool": pool}, "settings": settings, "seed": a.seed}
    created = call(base, "POST", "/sessions", body, token=a.token)
    sid, secret = created["id"], created["secret"]
    print(f"pool session {sid} over {created['session']['n_candidates']} candidates; its secret: {secret}")
    best = None
    for t in range(a.judgments + 1):
        if t == a.judgments // 2 and t > 0:
            # Two new behaviours the robot found meanwhile: mixtures of the first two candidates.
            rows = [[(x + y) / 2 for x, y in zip(pool["features"][0], pool["features"][-1])], pool["features"][0][::-1]]
            batch = {"features": rows}
            if "ids" in pool:
                batch["ids"] = [f"{sid}-new-{k}" for k in range(2)]
            if "media" in pool:
                batch["media"] = [pool["media"][0], pool["media"][-1]]
            r = call(base, "POST", f"/sessions/{sid}/candidates", batch, secret=secret, token=a.token)
            print(f"appended 2 candidates from index {r['first']}: the pool has {r['n_candidates']}")
        nxt = call(base, "GET", f"/sessions/{sid}/next", secret=secret, token=a.token)
        cand = nxt["candidate"]
        verdict = None
        if best is not None:
            if a.ask:
                ans = input(f"new: {describe(cand)}\nbest so far: {describe(best)}\n[b]etter, [w]orse, [c]an't tell? ")
                verdict = {"b": "better", "w": "worse"}.get(ans.strip()[:1].lower(), "cant_tell")
            else:
                verdict = "better" if utility(cand) > utility(best) else "worse"
        body = {"step": nxt["step"], "verdict": verdict, "candidate": cand["index"], "idempotency_key": f"{sid}-{nxt['step']}"}
        r = call(base, "POST", f"/sessions/{sid}/demonstrations", body, secret=secret, token=a.token)
        if verdict in (None, "better"):
            best = cand
        b = r["session"]["belief"]
        print(f"step {t:3d}: {verdict or 'baseline':9s} judgments {b['n_judgments']:3d}  ESS {b['ess']:8.1f}  {describe(cand)}")
    answer = call(base, "GET", f"/sessions/{sid}/best", secret=secret, token=a.token)
    names = answer.get("feature_names") or [f"feature {j + 1}" for j in range(dim)]
    print(f"best candidate: {describe(answer['candidate'])}")
    print("weights: " + ", ".join(f"{n} {w:+.2f}" for n, w in zip(names, answer["posterior_mean"])))
    return 0


def teach_choosing(a, base, sid, secret, horizon, rng):
    """The robot's loop when the expert names the best of K new demonstrations and the best so far."""
    nxt = call(base, "GET", f"/sessions/{sid}/next", secret=secret, token=a.token)
    best = demonstrate(nxt["behaviour"], horizon, rng)
    call(base, "POST", f"/sessions/{sid}/demonstrations", {"step": 0, "states": best}, secret=secret, token=a.token)
    told = 0
    while told < a.judgments:
        k = min(a.choose, a.judgments - told)
        shown = call(base, "GET", f"/sessions/{sid}/choice?k={k}", secret=secret, token=a.token)
        runs = [demonstrate(d["behaviour"], horizon, rng) for d in shown["demonstrations"]]
        if a.ask:
            ends = ", ".join(f"{j + 1}: ends at {s[-1]}" for j, s in enumerate(runs))
            ans = input(f"new demonstrations ({ends}); the best so far ends at {best[-1]}: the number of the best, 0 for the best so far, c can't tell? ").strip()
            choice = "cant_tell" if ans[:1].lower() == "c" else int(ans) - 1 if ans.isdigit() and 0 < int(ans) <= len(runs) else "kept"
        else:
            top = max(range(len(runs)), key=lambda j: score(runs[j]))
            choice = top if score(runs[top]) > score(best) else "kept"
        body = {"step": shown["step"], "choice": choice, "demonstrations": [{"states": s} for s in runs], "idempotency_key": f"{sid}-{shown['step']}"}
        r = call(base, "POST", f"/sessions/{sid}/choice", body, secret=secret, token=a.token)
        if isinstance(choice, int):
            best = runs[choice]
        told += r["recorded"]["k"]
        b = r["session"]["belief"]
        said = f"new {choice + 1} of {len(runs)}" if isinstance(choice, int) else f"{choice} ({len(runs)})"
        print(f"step {shown['step']:3d}: {said:13s} judgments {b['n_judgments']:3d}  ESS {b['ess']:8.1f}  certainty {b['certainty']:.2f}")
    return print_policy(a, base, sid, secret)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--url", default="http://127.0.0.1:8080")
    p.add_argument("--token", help="the server's access token, if it has one")
    p.add_argument("--judgments", type=int, default=10)
    p.add_argument("--particles", type=int, default=2000)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--ask", action="store_true", help="ask a person at the terminal for each verdict")
    p.add_argument("--choose", type=int, default=1, metavar="K", help="show K new demonstrations at once and name the best (default 1: a verdict on each)")
    p.add_argument("--pool", help="teach over the candidates of this ibps-pool/1 JSON file")
    p.add_argument("--prefer", help="with --pool: the scripted expert's weights, one per feature, comma-separated (default: all 1)")
    a = p.parse_args()
    base, rng = a.url.rstrip("/") + "/api", random.Random(a.seed)
    if a.pool:
        return teach_pool(a, base)

    settings = {"particles": a.particles, "thin": 20, "restarts": 20, "horizon": 60}
    created = call(base, "POST", "/sessions", {"name": "robot_client.py", "settings": settings, "seed": a.seed}, token=a.token)
    sid, secret = created["id"], created["secret"]
    horizon = created["session"]["settings"]["horizon"]
    print(f"session {sid} created; its secret (keep it to resume the session): {secret}")

    if a.choose > 1:
        return teach_choosing(a, base, sid, secret, horizon, rng)

    best = None
    for t in range(a.judgments + 1):
        nxt = call(base, "GET", f"/sessions/{sid}/next", secret=secret, token=a.token)
        states = demonstrate(nxt["behaviour"], horizon, rng)
        verdict = None
        if best is not None:
            if a.ask:
                ans = input(f"demonstration {t}: ends at {states[-1]}, best ends at {best[-1]}: [b]etter, [w]orse, [c]an't tell? ")
                verdict = {"b": "better", "w": "worse"}.get(ans.strip()[:1].lower(), "cant_tell")
            else:
                verdict = "better" if score(states) > score(best) else "worse"
        body = {"step": nxt["step"], "verdict": verdict, "states": states, "idempotency_key": f"{sid}-{nxt['step']}"}
        r = call(base, "POST", f"/sessions/{sid}/demonstrations", body, secret=secret, token=a.token)
        if verdict in (None, "better"):
            best = states
        b = r["session"]["belief"]
        print(f"step {t:3d}: {verdict or 'baseline':9s} judgments {b['n_judgments']:3d}  ESS {b['ess']:8.1f}  certainty {b['certainty']:.2f}")

    return print_policy(a, base, sid, secret)


def print_policy(a, base, sid, secret):
    """Fetches and prints the learned policy."""
    pol = call(base, "GET", f"/sessions/{sid}/policy", secret=secret, token=a.token)
    names = "^v<>."
    print("learned policy (^ v < > . per cell):")
    for r in range(ROWS):
        print("  " + " ".join(names[pol["best_policy"][r * COLS + c]] for c in range(COLS)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
