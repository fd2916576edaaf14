"""Shared fixtures: the `ibps` command built by cargo, and small learner settings."""

import os
import pathlib
import shutil

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]

# Small settings: a session of a few interactions takes well under a second.
SMALL = dict(particles=300, thin=5, restarts=4, samples=2)


@pytest.fixture(scope="session")
def ibps_bin() -> str:
    """The `ibps` binary: $IBPS_BIN, else the workspace's target/{release,debug}/ibps.

    A missing binary fails the tests that need it (build it with `cargo build -p ibps-cli`);
    it is never a reason to skip them.
    """
    candidates = [os.environ.get("IBPS_BIN")] if os.environ.get("IBPS_BIN") else [
        str(ROOT / "target" / "release" / "ibps"),
        str(ROOT / "target" / "debug" / "ibps"),
        shutil.which("ibps") or "",
    ]
    for c in candidates:
        if c and os.access(c, os.X_OK):
            return c
    pytest.fail(
        "the ibps binary was not found (set IBPS_BIN or run `cargo build -p ibps-cli`); tried "
        + ", ".join(c for c in candidates if c)
    )


@pytest.fixture
def small():
    return dict(SMALL)
