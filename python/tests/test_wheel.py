"""The wheel: its tags and metadata, and an install into fresh virtual environments with no
Rust toolchain on PATH, for every CPython from 3.9 to 3.13 found on the machine; and a source
build without cargo, which fails at once with a clear message.

The wheel is the one .ci/run builds (`pip wheel ./python`), named by $IBPS_WHEEL; without it the
wheel tests fail (they are never skipped). $IBPS_PYTHONS (colon-separated interpreter paths)
overrides the interpreters found.
"""

import glob
import os
import pathlib
import re
import shutil
import subprocess
import sys
import zipfile

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
MINORS = range(9, 14)


@pytest.fixture(scope="module")
def wheel() -> pathlib.Path:
    path = os.environ.get("IBPS_WHEEL")
    if not path:
        pytest.fail("IBPS_WHEEL is not set: build the wheel with `pip wheel ./python -w DIR` first")
    return pathlib.Path(path)


def path_without_cargo() -> str:
    """PATH with every directory that holds `cargo` or `rustc` left out."""
    dirs = os.environ.get("PATH", "").split(os.pathsep)
    keep = [d for d in dirs if d and not any(os.path.exists(os.path.join(d, t)) for t in ("cargo", "rustc"))]
    path = os.pathsep.join(keep)
    assert shutil.which("cargo", path=path) is None
    return path


def interpreters() -> dict[str, str]:
    """CPython 3.9 ... 3.13 interpreters on this machine, by version."""
    if os.environ.get("IBPS_PYTHONS"):
        candidates = os.environ["IBPS_PYTHONS"].split(":")
    else:
        candidates = [sys.executable]
        for m in MINORS:
            candidates += [shutil.which(f"python3.{m}") or ""]
            candidates += glob.glob(os.path.expanduser(f"~/.pyenv/versions/3.{m}.*/bin/python3.{m}"))
    found = {}
    for c in candidates:
        if not c or not os.access(c, os.X_OK):
            continue
        v = subprocess.run([c, "-c", "import sys; print('%d.%d' % sys.version_info[:2])"],
                           capture_output=True, text=True).stdout.strip()
        if v and int(v.split(".")[1]) in MINORS:
            found.setdefault(v, c)
    return found


def test_the_wheel_is_manylinux_abi3_for_cpython_3_9_on(wheel):
    assert re.fullmatch(
        r"ibps-0\.1\.0-cp39-abi3-(manylinux2014_x86_64\.manylinux_2_17_x86_64|manylinux_2_17_x86_64\.manylinux2014_x86_64)\.whl",
        wheel.name,
    ), wheel.name
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        meta = z.read(next(n for n in names if n.endswith(".dist-info/METADATA"))).decode()
        tags = z.read(next(n for n in names if n.endswith(".dist-info/WHEEL"))).decode()
        so = z.read("ibps/_ibps.abi3.so")
    assert "Tag: cp39-abi3-manylinux_2_17_x86_64" in tags
    assert "Root-Is-Purelib: false" in tags
    # No glibc symbol newer than manylinux_2_17 allows.
    versions = {tuple(map(int, v.split(b"."))) for v in re.findall(rb"GLIBC_(\d+\.\d+)", so)}
    assert versions and max(versions) <= (2, 17), sorted(versions)
    # What a package index shows.
    assert "Requires-Python: >=3.9" in meta
    for field in ["Project-URL: Repository, ", "Project-URL: Documentation, ",
                  "Provides-Extra: gymnasium", "Provides-Extra: examples", "Requires-Dist: numpy"]:
        assert field in meta, field
    assert "Requires-Dist: matplotlib" in meta
    # The package and its stubs; no build helper or test.
    for n in ["ibps/__init__.py", "ibps/errors.py", "ibps/_ibps.pyi", "ibps/py.typed"]:
        assert n in names, n
    assert not [n for n in names if n.startswith(("_build/", "tests/"))]


SMOKE = """
import pickle, shutil, sys
assert shutil.which("cargo") is None
import ibps
mdp = ibps.Mdp.gridworld()
l = ibps.Learner(mdp, seed=1, particles=200, thin=5, restarts=3, samples=2)
l.tell(l.features(mdp.sample(l.ask(), horizon=30)))
w = ibps.gridworld_utility()
for t in range(1, 4):
    u = l.features(mdp.sample(l.ask(), horizon=30, seed=t))
    l.tell(u, "better" if u @ w > l.u_best @ w else "worse")
again = pickle.loads(pickle.dumps(l))
assert (again.ask() == l.ask()).all()
assert len(ibps.run(interactions=2, particles=200, thin=5, restarts=3, samples=2)) == 2
print("ok", sys.version_info[:2], ibps.__version__)
"""


def test_the_wheel_installs_without_rust_on_every_python_here(wheel, tmp_path):
    found = interpreters()
    assert found, "no CPython 3.9 to 3.13 found"
    print("interpreters:", found)
    env = {**os.environ, "PATH": path_without_cargo()}
    for version, python in sorted(found.items()):
        venv = tmp_path / f"venv{version}"
        subprocess.run([python, "-m", "venv", str(venv)], check=True, env=env)
        pip = subprocess.run(
            [str(venv / "bin" / "python"), "-m", "pip", "install", "--quiet", str(wheel)],
            capture_output=True, text=True, env=env,
        )
        assert pip.returncode == 0, (version, pip.stderr)
        run = subprocess.run([str(venv / "bin" / "python"), "-c", SMOKE],
                             capture_output=True, text=True, env=env, cwd=tmp_path)
        assert run.returncode == 0 and run.stdout.startswith("ok"), (version, run.stderr)


def test_a_source_build_without_cargo_fails_with_a_clear_message(tmp_path):
    # pip's own build isolation would fetch maturin first; this uses the maturin installed here.
    try:
        import maturin  # noqa: F401
    except ImportError:
        pytest.fail("the source-build check needs maturin installed (pip install maturin)")
    env = {**os.environ, "PATH": path_without_cargo()}
    p = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
         str(ROOT / "python"), "-w", str(tmp_path)],
        capture_output=True, text=True, env=env, timeout=120,
    )
    assert p.returncode != 0
    out = p.stdout + p.stderr
    assert "needs Rust: `cargo` was not found on PATH" in out, out
    assert "prebuilt wheel" in out
    assert "Installing Rust" not in out and "rustup-init" not in out
    assert not list(tmp_path.glob("*.whl"))
