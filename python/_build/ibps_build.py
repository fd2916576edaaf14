"""The build backend of the ``ibps`` package: maturin's, with three differences.

- A source build without a Rust toolchain fails at once with a message saying what to install,
  instead of maturin downloading a toolchain (over a gigabyte) into a temporary directory.
- On Linux the wheel is ``manylinux_2_17`` (``manylinux2014``): the extension is linked by zig
  (the ``ziglang`` package from PyPI, added to the build requirements) against glibc 2.17's
  symbols, so the one abi3 wheel installs on any x86_64 Linux with glibc 2.17 or later and
  CPython 3.9 or later, and could be published. ``-C ibps.manylinux=off`` (pip's
  ``--config-settings``) builds with the system's linker instead, giving a ``linux_x86_64``
  wheel for this machine only.
- Every other hook is maturin's own.
"""

from __future__ import annotations

import os
import shutil
import sys
from typing import Any, Mapping, Optional

# Before maturin is imported: never install Rust behind the user's back.
os.environ["MATURIN_NO_INSTALL_RUST"] = "1"

import maturin  # noqa: E402

# The hooks this module leaves as they are.
build_sdist = maturin.build_sdist
get_requires_for_build_sdist = maturin.get_requires_for_build_sdist
prepare_metadata_for_build_editable = maturin.prepare_metadata_for_build_editable

# The manylinux tag the wheel gets on Linux, and the zig that links it.
MANYLINUX = "manylinux_2_17"
ZIG = "ziglang>=0.13,<0.18"

NO_RUST = """
Building the ibps package from source needs Rust: `cargo` was not found on PATH.

Either install a prebuilt wheel (`pip install ibps-*.whl`, which needs no Rust), or install
Rust 1.89 or later (https://rustup.rs, or your system's `cargo` package), make sure `cargo` is
on PATH, and run the same command again.
"""


def _require_cargo() -> None:
    """Stops the build, with NO_RUST as the message (and no traceback), when cargo is missing."""
    if shutil.which("cargo") is None:
        raise SystemExit(NO_RUST)


def _manylinux(config_settings: Optional[Mapping[str, Any]]) -> bool:
    if not sys.platform.startswith("linux"):
        return False
    setting = (config_settings or {}).get("ibps.manylinux", "on")
    return str(setting).lower() not in {"off", "0", "false", "no"}


def _with_compatibility(config_settings: Optional[Mapping[str, Any]]) -> dict[str, Any]:
    """``config_settings`` with maturin's ``--compatibility`` and ``--zig`` arguments added
    (unless the caller gave a compatibility of their own)."""
    settings = dict(config_settings or {})
    args = maturin.get_maturin_pep517_args(settings)
    if _manylinux(settings) and not any(a.startswith(("--compatibility", "--manylinux")) for a in args):
        args = ["--compatibility", MANYLINUX, "--zig", *args]
    settings["maturin.build-args"] = args
    settings.pop("build-args", None)
    return settings


def get_requires_for_build_wheel(config_settings: Optional[Mapping[str, Any]] = None) -> list[str]:
    _require_cargo()
    requires = list(maturin.get_requires_for_build_wheel(config_settings))
    if _manylinux(config_settings):
        requires.append(ZIG)
    return requires


def prepare_metadata_for_build_wheel(
    metadata_directory: str, config_settings: Optional[Mapping[str, Any]] = None
) -> str:
    _require_cargo()
    return maturin.prepare_metadata_for_build_wheel(metadata_directory, config_settings)


def build_wheel(
    wheel_directory: str,
    config_settings: Optional[Mapping[str, Any]] = None,
    metadata_directory: Optional[str] = None,
) -> str:
    _require_cargo()
    return maturin.build_wheel(
        wheel_directory, _with_compatibility(config_settings), metadata_directory
    )


def get_requires_for_build_editable(
    config_settings: Optional[Mapping[str, Any]] = None,
) -> list[str]:
    _require_cargo()
    return list(maturin.get_requires_for_build_editable(config_settings))


def build_editable(
    wheel_directory: str,
    config_settings: Optional[Mapping[str, Any]] = None,
    metadata_directory: Optional[str] = None,
) -> str:
    _require_cargo()
    return maturin.build_editable(wheel_directory, config_settings, metadata_directory)
