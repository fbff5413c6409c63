"""Bad input never gives a traceback: a one-line `PROG: error: ...` and exit 2, before any work
(issue 15, sections 4 and 5).  Real files, real subprocess runs of the commands."""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from t2f.convention import Y_UP_TO_Z_UP
from t2f.dogmotion import DogMotion, load_dog_bvh, save_dog_bvh
from t2f.human import load_human
from t2f.skeleton import H, HUMAN_NAME_MAPS

ROOT = Path(__file__).resolve().parents[1]
FIX = ROOT / "tests" / "fixtures"
BANDAI = FIX / "human" / "bandai_walk_excerpt.bvh"
DOG = FIX / "dog" / "D1_009_KAN01_001_excerpt.bvh"
SESSION = FIX / "sessions" / "tennis_jump.jsonl"
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MUJOCO_GL": "egl"}
CLI = {"t2f-retarget": "t2f.cli.retarget", "t2f-live": "sim.live.cli", "t2f-sim": "sim.cli"}


def run(prog: str, *args, cwd=ROOT, timeout=180) -> subprocess.CompletedProcess:
    code = f"import sys; sys.argv[0] = {prog!r}; from {CLI[prog]} import main; sys.exit(main())"
    return subprocess.run([sys.executable, "-c", code, *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, env=ENV, timeout=timeout)


def one_line_error(r: subprocess.CompletedProcess, prog: str, pattern: str) -> str:
    assert "Traceback" not in r.stderr, r.stderr
    assert r.returncode == 2, (r.returncode, r.stderr)
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith(f"{prog}: error: "), r.stderr
    assert re.search(pattern, last), last
    return last


# ------------------------------------------------------------------ files built from fixtures
def _bvh_text() -> str:
    return BANDAI.read_text()


@pytest.fixture(scope="module")
def bad(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("bad")
    text = _bvh_text()
    head, motion = text.split("MOTION", 1)
    lines = motion.strip().splitlines()          # Frames:, Frame Time:, rows
    out = {}
    out["frames0"] = d / "frames0.bvh"
    out["frames0"].write_text(head + "MOTION\nFrames: 0\n" + lines[1] + "\n")
    out["nan_offset"] = d / "nan_offset.bvh"
    i = head.index("OFFSET", head.index("JOINT"))
    out["nan_offset"].write_text(head[:i] + "OFFSET nan nan nan\n" + head[i:].split("\n", 1)[1]
                                 + "MOTION" + motion)
    # the wrong unit: every length x100 (Bandai carries positions on every joint)
    scaled = re.sub(r"OFFSET\s+(\S+)\s+(\S+)\s+(\S+)",
                    lambda m: "OFFSET " + " ".join(f"{float(v) * 100:.4f}" for v in m.groups()), head)
    chans = []
    for ln in head.splitlines():
        if "CHANNELS" in ln:
            chans += ln.split()[2:]
    rows = [" ".join(f"{float(v) * (100 if c.endswith('position') else 1):.4f}"
                     for v, c in zip(r.split(), chans)) for r in lines[2:]]
    out["x100"] = d / "x100.bvh"
    out["x100"].write_text(scaled + "MOTION\n" + "\n".join(lines[:2] + rows) + "\n")
    scaled7 = re.sub(r"OFFSET\s+(\S+)\s+(\S+)\s+(\S+)",
                     lambda m: "OFFSET " + " ".join(f"{float(v) * 7:.4f}" for v in m.groups()), head)
    rows7 = [" ".join(f"{float(v) * (7 if c.endswith('position') else 1):.4f}"
                      for v, c in zip(r.split(), chans)) for r in lines[2:]]
    out["x7"] = d / "x7.bvh"                        # no unit makes this a person
    scaled10 = re.sub(r"OFFSET\s+(\S+)\s+(\S+)\s+(\S+)",
                      lambda m: "OFFSET " + " ".join(f"{float(v) * 10:.4f}" for v in m.groups()), head)
    rows10 = [" ".join(f"{float(v) * (10 if c.endswith('position') else 1):.4f}"
                       for v, c in zip(r.split(), chans)) for r in lines[2:]]
    out["mm"] = d / "mm.bvh"                        # the Bandai clip in millimetres
    out["mm"].write_text(scaled10 + "MOTION\n" + "\n".join(lines[:2] + rows10) + "\n")
    out["x7"].write_text(scaled7 + "MOTION\n" + "\n".join(lines[:2] + rows7) + "\n")
    out["fewer"] = d / "fewer.bvh"                  # declares 20 frames, holds 150
    out["fewer"].write_text(head + "MOTION\nFrames: 20\n" + "\n".join(lines[1:]) + "\n")
    out["nokeys"] = d / "nokeys.npz"
    np.savez(out["nokeys"], frames=np.zeros((10, 22, 3)))
    out["flat"] = d / "flat.npz"                    # joint positions, all at one point
    np.savez(out["flat"], positions=np.zeros((10, 22, 3)), fps=np.array(20.0))
    out["amass"] = d / "amass.npz"                  # SMPL parameters, not joints
    np.savez(out["amass"], poses=np.zeros((10, 156)), trans=np.zeros((10, 3)), betas=np.zeros(16),
             mocap_framerate=np.array(120.0))
    out["features"] = d / "vecs.npy"                # HumanML3D new_joint_vecs
    np.save(out["features"], np.zeros((40, 263), dtype=np.float32))
    out["unnamed"] = d / "unnamed.npy"              # 17 unnamed joints: not SMPL order
    np.save(out["unnamed"], np.zeros((40, 17, 3)))
    # a SAMP-layout npz from the Bandai clip (Z up), with other joint names, and Y up
    h = load_human(BANDAI)
    nmap = HUMAN_NAME_MAPS["samp"]
    names = list(nmap.values())
    pos = np.stack([h.positions[:, H[k]] for k in nmap], axis=1)
    t, j = pos.shape[:2]
    samp = dict(names=np.array(names), pos=pos, rot=np.tile(np.eye(3), (t, j, 1, 1)),
                rest_rot=np.tile(np.eye(3), (j, 1, 1)), fps=np.array(60.0))
    out["samp_z"] = d / "samp_z.npz"
    np.savez(out["samp_z"], **samp, up=np.array("z"))
    out["samp_y"] = d / "samp_y.npz"
    c = Y_UP_TO_Z_UP
    np.savez(out["samp_y"], **{**samp, "pos": pos @ c, "rot": c.T @ samp["rot"] @ c,
                               "rest_rot": c.T @ samp["rest_rot"] @ c}, up=np.array("y"))
    out["othernames"] = d / "other.npz"
    np.savez(out["othernames"], **{**samp, "names": np.array([f"J{i}" for i in range(j)])}, up=np.array("z"))
    out["samp_y_noup"] = d / "samp_y_noup.npz"     # Y up, without saying so
    np.savez(out["samp_y_noup"], **{**samp, "pos": pos @ c, "rot": c.T @ samp["rot"] @ c,
                                    "rest_rot": c.T @ samp["rest_rot"] @ c})
    # the same SAMP layout under SMPL joint names (rotations of another convention: positions used)
    smpl = {"pelvis": "pelvis", "torso": "spine2", "head": "head"}
    for sd in ("left", "right"):
        smpl.update({f"{sd}_upper_arm": f"{sd}_shoulder", f"{sd}_lower_arm": f"{sd}_elbow",
                     f"{sd}_hand": f"{sd}_wrist", f"{sd}_thigh": f"{sd}_hip", f"{sd}_shin": f"{sd}_knee",
                     f"{sd}_foot": f"{sd}_ankle"})
    out["samp_smpl_names"] = d / "samp_smpl.npz"
    np.savez(out["samp_smpl_names"], **{**samp, "names": np.array([smpl[n] for n in names])}, up=np.array("z"))
    # sessions: header only, NaN landmarks in a present pose
    src = SESSION.read_text().splitlines()
    out["header_only"] = d / "header.jsonl"
    out["header_only"].write_text(src[0] + "\n")
    nan_lines = [src[0]]
    for k, ln in enumerate(src[1:]):
        fr = json.loads(ln)
        if 20 <= k < 40 and fr.get("lm"):
            fr["lm"][11][0] = None
            fr["lm"][12][1] = float("nan")
        nan_lines.append(json.dumps(fr))
    out["nan_session"] = d / "nan.jsonl"
    out["nan_session"].write_text("\n".join(nan_lines) + "\n")
    # a dog whose root teleports 5 m at frame 150
    m = load_dog_bvh(DOG)
    p = m.positions.copy()
    p[150:] += np.array([5.0, 0.0, 0.0])
    out["teleport"] = d / "teleport.bvh"
    save_dog_bvh(out["teleport"], DogMotion(p, m.rotations))
    return out


# ------------------------------------------------------------------ t2f-retarget
@pytest.mark.parametrize("args,pattern", [
    (["--steps", "0"], r"argument --steps: must be in 1\.\.1000; got 0"),
    (["--threads", "0"], r"argument --threads: must be in 1\.\.256"),
    (["--gamma", "nan"], r"argument --gamma: must be a number in \(0, 5\]; got nan"),
    (["--gamma", "1e6"], r"argument --gamma: must be a number in \(0, 5\]; got 1e6"),
    (["--seed", "99999999999999999999"], r"argument --seed: must be in 0\.\.4294967295"),
    (["--tau", "inf"], r"argument --tau: must be a number in \[0, 1\]"),
    (["--mode", "0:5=walk,4:9=sit"], r"mode ranges 0:5=walk and 4:9=sit overlap"),
    (["--mode", "nan:5=walk"], r"times must be finite"),
])
def test_retarget_bad_numbers(tmp_path, args, pattern):
    one_line_error(run("t2f-retarget", BANDAI, "-o", tmp_path / "d.bvh", *args), "t2f-retarget", pattern)
    assert not (tmp_path / "d.bvh").exists()


def test_retarget_output_is_a_directory(tmp_path):
    one_line_error(run("t2f-retarget", BANDAI, "-o", tmp_path), "t2f-retarget",
                   r"argument -o/--output: .* is a directory")
    one_line_error(run("t2f-retarget", BANDAI, "-o", tmp_path / "d.bvh", "--json", tmp_path),
                   "t2f-retarget", r"argument --json: .* is a directory")


@pytest.mark.parametrize("name,pattern", [
    ("frames0", r"no motion \('Frames: 0'\)"),
    ("nan_offset", r"nan_offset\.bvh:\d+: OFFSET: 'nan' is not a finite number"),
    ("x100", r"the performer is 1\d\d m tall .*wrong unit; the values look x100"),
    ("x7", r"the performer is 9\.\d+ m tall \(a standing adult is 1\.4-2\.1 m\): wrong unit"),
    ("nokeys", r"no human motion: has frames; want SAMP layout \(names, pos, rot, rest_rot, fps\) or joint "
               r"positions \(pos\|positions\|joints"),
    ("flat", r"the head and the feet are at the same place: not a body"),
    ("amass", r"AMASS SMPL parameters \(poses, trans, betas\), not joint positions: .*new_joints"),
    ("features", r"HumanML3D features \(T, 263: new_joint_vecs\), not joint positions"),
    ("unnamed", r"17 unnamed joints; unnamed arrays are read in SMPL order \(22, 24, 52 or 55 joints\)"),
    ("othernames", r"unknown human skeleton in .*other\.npz: no rig has all the roles; .* lacks pelvis, head, "
                   r"l_shoulder.* \(joints: J0, J1, .*J14\); rigs read: bandai, "),
])
def test_retarget_bad_files(tmp_path, bad, name, pattern):
    one_line_error(run("t2f-retarget", bad[name], "-o", tmp_path / "d.bvh"), "t2f-retarget", pattern)


def test_bvh_declaring_fewer_frames_warns(bad, capfd):
    h = load_human(bad["fewer"])
    err = capfd.readouterr().err
    assert "'Frames: 20' but the file holds 150 frames; reading the first 20" in err
    assert h.n_frames < 50             # 20 frames at 30 fps, resampled to 60


def test_y_up_npz_reads_like_z_up(bad):
    z, y = load_human(bad["samp_z"]), load_human(bad["samp_y"])
    assert np.allclose(z.positions, y.positions, atol=1e-9)
    assert 1.4 < y.stature_m() < 2.1
    assert np.allclose(load_human(bad["samp_y_noup"]).positions, z.positions, atol=1e-9)   # up measured


def test_npz_with_other_joint_names(bad):
    """The SAMP layout under SMPL names: read by roles (positions; toes and nose from the facing)."""
    z, s = load_human(bad["samp_z"]), load_human(bad["samp_smpl_names"])
    assert s.convention == "smpl"
    for j in ("pelvis", "head", "l_wrist", "r_knee", "l_ankle"):
        assert np.abs(s.positions[:, H[j]] - z.positions[:, H[j]]).max() < 0.06, j     # a floor shift at most


def test_bvh_in_another_unit_is_rescaled_with_a_warning(bad, capfd):
    """A Bandai file in mm: no Bandai performer is 17 m tall, in mm this one is 1.7 m."""
    h, ref = load_human(bad["mm"]), load_human(BANDAI)
    err = capfd.readouterr().err
    assert "in the Bandai Namco motion dataset unit (0.01 m) the performer would be 1" in err
    assert "m tall; read in mm instead (1." in err
    assert np.allclose(h.positions, ref.positions, atol=1e-5)


# ------------------------------------------------------------------ t2f-live
def test_live_header_only_session(bad, tmp_path):
    one_line_error(run("t2f-live", "--source", bad["header_only"], "--bvh", tmp_path / "d.bvh", "--quiet"),
                   "t2f-live", r"holds only its header, no frames")
    assert not (tmp_path / "d.bvh").exists()


@pytest.mark.parametrize("args,pattern", [
    (["--bvh", "{tmp}"], r"argument --bvh: .* is a directory"),
    (["--json", "{tmp}/"], r"argument --json: .* is a directory"),
    (["--steps", "0"], r"argument --steps: must be in 1\.\.1000"),
    (["--threads", "0"], r"argument --threads: must be in 1\.\.256"),
    (["--seed", "99999999999999999999"], r"argument --seed: must be in 0\.\.4294967295"),
    (["--fov", "nan"], r"argument --fov: must be a number in \[1, 179\]"),
    (["--mode", "0:3=walk,2:5=sit"], r"overlap"),
])
def test_live_bad_arguments(tmp_path, args, pattern):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    one_line_error(run("t2f-live", "--source", SESSION, "--quiet", *args), "t2f-live", pattern)


def test_live_nan_landmarks_are_no_person_with_a_warning(bad, tmp_path):
    out = tmp_path / "d.bvh"
    r = run("t2f-live", "--source", bad["nan_session"], "--bvh", out, "--quiet", "--steps", "5")
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert "a present pose with NaN landmarks; such frames are read as no person" in r.stderr
    assert out.read_text().startswith("HIERARCHY")


# ------------------------------------------------------------------ t2f-sim
def test_sim_teleporting_root(bad, tmp_path):
    one_line_error(run("t2f-sim", bad["teleport"], "--report", tmp_path / "r.json"), "t2f-sim",
                   r"the root jumps 5\.\d\d m between frames 149 and 150 .*a cut or a teleport")


def test_sim_report_is_a_directory(tmp_path):
    one_line_error(run("t2f-sim", DOG, "--report", tmp_path), "t2f-sim", r"argument --report: .* is a directory")


def test_live_on_a_still_image_sees_the_person(tmp_path):
    """A still image (or a one-frame video) holds one picture: the tracker is shown it as often
    as its presence gate needs, so the person in it is seen (issue 15: 'no person in view')."""
    out = tmp_path / "s.json"
    r = run("t2f-live", "--source", FIX / "capture" / "tennis_standing.jpg", "--bvh", tmp_path / "d.bvh",
            "--json", out, "--quiet", "--steps", "2")
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert "no person in view" not in r.stderr
    s = json.loads(out.read_text())
    assert s["frames"] == 1 and s["person_fraction"] == 1.0
    assert load_dog_bvh(tmp_path / "d.bvh").n_frames >= 2
