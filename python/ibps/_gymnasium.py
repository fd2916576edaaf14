"""Conversion of gymnasium's model-exposing environments into ``ibps-mdp/1`` documents.

Used by :meth:`ibps.Mdp.from_gymnasium`. An environment qualifies when ``env.unwrapped`` has
``P`` (``P[s][a]`` a list of ``(probability, next_state, reward, terminated)``, as gymnasium's
toy-text environments FrozenLake, CliffWalking and Taxi have) and ``initial_state_distrib``
(the start distribution); an environment without either is refused with a ValueError.

- A state reached by a terminating transition is *terminal*: it becomes absorbing (every action
  leads back to it with probability 1), whatever ``P`` says about leaving it.
- Repeated successors of one ``(state, action)`` are merged (their probabilities add up, in the
  order they appear).
- Features are one-hot (one per state); ``Mdp.from_gymnasium(env, features=...)`` replaces them
  after the conversion. Rewards are not used (the utility is the teacher's).
- Grid environments (FrozenLake, CliffWalking) get a layout and state names ``"(row, col) X"``
  with X the map's letter; the toy-text environments get their action names.
"""

from __future__ import annotations

import json
from typing import Any

FORMAT = "ibps-mdp/1"

ACTION_NAMES = {
    "FrozenLakeEnv": ["left", "down", "right", "up"],
    "CliffWalkingEnv": ["up", "right", "down", "left"],
    "TaxiEnv": ["south", "north", "east", "west", "pickup", "dropoff"],
}


def _grid(env: Any, n_states: int):
    """(rows, cols, letters) for grid environments whose states are row * cols + col."""
    desc = getattr(env, "desc", None)
    if type(env).__name__ == "FrozenLakeEnv" and desc is not None:
        rows, cols = int(env.nrow), int(env.ncol)
        letters = [[c.decode() if isinstance(c, bytes) else str(c) for c in row] for row in desc]
    elif type(env).__name__ == "CliffWalkingEnv":
        rows, cols = (int(x) for x in env.shape)
        letters = [["." for _ in range(cols)] for _ in range(rows)]
        letters[rows - 1][0] = "S"
        letters[rows - 1][cols - 1] = "G"
        for c in range(1, cols - 1):
            letters[rows - 1][c] = "C"
    else:
        return None
    if rows * cols != n_states:
        return None
    return rows, cols, letters


def mdp_document(env: Any) -> str:
    """The ``ibps-mdp/1`` JSON text of a gymnasium environment that exposes its model."""
    u = getattr(env, "unwrapped", env)
    P = getattr(u, "P", None)
    if not isinstance(P, dict) or not P:
        raise ValueError(
            f"{type(u).__name__} does not expose its model: env.unwrapped.P "
            "(P[s][a] = [(probability, next_state, reward, terminated), ...]) is missing"
        )
    n_states = len(P)
    if sorted(P) != list(range(n_states)):
        raise ValueError("env.unwrapped.P: the states must be 0 .. n-1")
    n_actions = len(P[0])
    terminal = set()
    for s in range(n_states):
        if len(P[s]) != n_actions or sorted(P[s]) != list(range(n_actions)):
            raise ValueError(f"env.unwrapped.P[{s}]: expected the actions 0 .. {n_actions - 1}")
        for a in range(n_actions):
            for k, outcome in enumerate(P[s][a]):
                if len(outcome) < 4:
                    raise ValueError(
                        f"env.unwrapped.P[{s}][{a}][{k}]: expected (probability, next_state, reward, terminated)"
                    )
                p, nxt, _reward, done = outcome[:4]
                if done and float(p) > 0.0:
                    terminal.add(int(nxt))
    transitions = []
    for s in range(n_states):
        rows = []
        for a in range(n_actions):
            if s in terminal:
                rows.append([[s, 1.0]])
                continue
            merged: dict[int, float] = {}
            for p, nxt, *_ in P[s][a]:
                merged[int(nxt)] = merged.get(int(nxt), 0.0) + float(p)
            rows.append([[t, p] for t, p in merged.items() if p > 0.0])
        transitions.append(rows)
    distrib = getattr(u, "initial_state_distrib", None)
    if distrib is None:
        raise ValueError(
            f"{type(u).__name__} has no initial_state_distrib: the start distribution is unknown"
        )
    start = [[int(s), float(p)] for s, p in enumerate(distrib) if float(p) > 0.0]
    spec = getattr(u, "spec", None) or getattr(env, "spec", None)
    name = spec.id if spec is not None and getattr(spec, "id", None) else type(u).__name__
    doc: dict[str, Any] = {
        "format": FORMAT,
        "name": name,
        "num_states": n_states,
        "num_actions": n_actions,
        "start": start,
        "transitions": transitions,
    }
    actions = ACTION_NAMES.get(type(u).__name__)
    if actions is not None and len(actions) == n_actions:
        doc["action_names"] = actions
    grid = _grid(u, n_states)
    if grid is not None:
        rows, cols, letters = grid
        doc["name"] = f"{name} {rows}x{cols}"
        doc["state_names"] = [f"({r}, {c}) {letters[r][c]}" for r in range(rows) for c in range(cols)]
        doc["layout"] = {
            "rows": rows,
            "cols": cols,
            "cells": [[r, c] for r in range(rows) for c in range(cols)],
        }
    return json.dumps(doc)
