"""What pickle calls to rebuild an ``Mdp``, a ``Pool`` or a ``Learner`` (see their ``__reduce__``)."""

from __future__ import annotations

import warnings
from typing import Any

from ._ibps import Learner, Mdp, Pool


def restore_mdp(document: str) -> Mdp:
    """The model of an ``ibps-mdp/1`` JSON document."""
    return Mdp.from_json(document)


def restore_pool(document: str) -> Pool:
    """The pool of an ``ibps-pool/1`` JSON document."""
    return Pool.from_json(document)


def restore_learner(state: dict[str, Any]) -> Learner:
    """The learner of a pickled state: its model (or pool), seed and settings, and its history
    replayed (which rebuilds it bit for bit)."""
    if state.get("format") != "ibps-learner/1":
        raise ValueError(f"not a pickled ibps learner: format {state.get('format')!r}")
    world = Pool.from_json(state["pool"]) if "pool" in state else Mdp.from_json(state["mdp"])
    # The settings' warnings (few particles for D, a short discount) were given when the learner
    # was made; a restore does not repeat them.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return Learner.replay(world, state["history"], seed=state["seed"], **state["settings"])
