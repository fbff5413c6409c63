"""The kit as a user installs it: build the wheel from the tracked tree, check that every file the
code reads at run time is inside, and run the installed (not editable) copy.

Offline and fast: the wheel is built without build isolation from a copy of the tracked files
(so nothing is written into the checkout), and installed with --no-deps into a target folder that
is put first on the path; the dependencies are the ones already in this venv.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("capture", "t2f", "sim", "drivers")
# tracked files inside the packages that no code reads at run time (figures for the docs)
NOT_RUNTIME = re.compile(r"^t2f/checkpoints/.*_loss\.png$")
# the files the code opens through Path(__file__) (see t2f/rollout.py, sim/reference.py,
# capture/pose/*, t2f/generator.py, t2f/evaluation/vae.py, t2f/data/mann.py)
RUNTIME_FILES = [
    "t2f/splits/default_poses.npz",
    "t2f/splits/mann_validation.txt",
    "t2f/splits/mann_exclude.txt",
    "t2f/checkpoints/trajectory.pt",
    "t2f/checkpoints/fullbody.pt",
    "t2f/checkpoints/motion_vae.pt",
    "sim/mann_reference.json",
    "capture/models/pose_landmark_full.tflite",
    "capture/models/pose_detection.tflite",
    "drivers/example_rig.toml",
    "drivers/example_rig_dynamixel.toml",
]
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MUJOCO_GL": "egl"}


def _tracked_files() -> list[str]:
    out = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout
    return [f for f in out.splitlines() if (ROOT / f).is_file()]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    for f in _tracked_files():
        if f.split("/")[0] in PACKAGES or "/" not in f:
            (src / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / f, src / f)
    dist = tmp / "dist"
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", ".", "--no-deps",
                        "--no-build-isolation", "--no-index", "-q", "-w", str(dist)],
                       cwd=src, capture_output=True, text=True, env=ENV)
    assert r.returncode == 0, r.stdout + r.stderr
    (whl,) = dist.glob("two2four-*.whl")
    return whl


def test_no_wheel_committed():
    assert not [f for f in _tracked_files() if f.endswith(".whl")]


def test_every_runtime_file_is_in_the_wheel(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    missing = [f for f in RUNTIME_FILES if f not in names]
    assert not missing, f"not in {wheel.name}: {missing}"
    # and every other tracked data file inside a package, so a new one cannot be forgotten
    data = [f for f in _tracked_files() if f.split("/")[0] in PACKAGES
            and not f.endswith(".py") and "__pycache__" not in f and not NOT_RUNTIME.match(f)]
    assert not [f for f in data if f not in names]


def test_wheel_dependencies_and_pins(wheel):
    meta = next(n for n in zipfile.ZipFile(wheel).namelist() if n.endswith(".dist-info/METADATA"))
    text = zipfile.ZipFile(wheel).read(meta).decode()
    requires = [l.split(":", 1)[1].strip() for l in text.splitlines() if l.startswith("Requires-Dist:")]
    main = [r for r in requires if "extra ==" not in r]
    assert any(r.startswith("ai-edge-litert") for r in main), main
    assert "torch==2.13.0" in (ROOT / "constraints.txt").read_text().split()


def test_installed_wheel_runs(wheel, tmp_path):
    site = tmp_path / "site"
    r = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "-q",
                        "--target", str(site), str(wheel)], capture_output=True, text=True, env=ENV)
    assert r.returncode == 0, r.stdout + r.stderr
    env = {**ENV, "PYTHONPATH": str(site)}
    probe = (
        "import t2f, sim, capture, drivers\n"
        "from t2f.rollout import POSES_FILE\n"
        "from sim.reference import REFERENCE_PATH\n"
        "from capture.pose.landmark_model import LANDMARK_MODEL\n"
        "import numpy as np, json\n"
        "for m in (t2f, sim, capture, drivers): assert m.__file__.startswith(%r), m.__file__\n"
        "np.load(POSES_FILE); json.loads(REFERENCE_PATH.read_text()); assert LANDMARK_MODEL.is_file()\n"
        "print('ok')\n" % str(site)
    )
    r = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, capture_output=True,
                       text=True, env=env)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stdout + r.stderr
    # a real command from the installed copy: retarget a committed human clip
    out = tmp_path / "dog.bvh"
    r = subprocess.run([sys.executable, "-c", "import sys; from t2f.cli.retarget import main; "
                        "sys.argv[0] = 't2f-retarget'; main()",
                        str(ROOT / "tests/fixtures/human/bandai_walk_excerpt.bvh"), "-o", str(out),
                        "--threads", "1"],
                       cwd=tmp_path, capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert out.read_text().startswith("HIERARCHY")
