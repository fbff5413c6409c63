"""Any humanoid rig, by roles: which of a file's joints is the pelvis, the left knee, ...

A human clip can come from any tool, and each names its joints its own way ("LeftUpLeg",
"thigh_l", "upper_arm.L", "left_hip", "mixamorig:LeftUpLeg").  The kit only needs 18 *roles*
(the canonical joints of t2f.skeleton.HUMAN_JOINTS but the nose, which is synthesised), so each
rig family is an alias table role -> joint names, and a file is matched to the family whose
table finds the most of its roles.  The same word means different joints in different families
("foot" is the ankle in Mixamo, the ball of the foot in SMPL), which is why the tables are per
family and never merged.

Names are compared after ``normal_name``: a namespace (``mixamorig:``, ``Armature|``, Rigify's
``DEF-``) is dropped, case and separators ignored.  The families that were already read before
this module (Bandai, CMU, iClone, SAMP) keep their tables in t2f.skeleton.HUMAN_NAME_MAPS; their
measured units stay in t2f.skeleton.HUMAN_UNITS.  Every other family's unit and up axis are
measured from the skeleton (t2f.human).
"""
from __future__ import annotations

import re
from dataclasses import dataclass

from t2f.skeleton import HUMAN_JOINTS, HUMAN_NAME_MAPS

#: the roles a rig is read by: the canonical joints but the nose (synthesised from the head)
ROLES = tuple(n for n in HUMAN_JOINTS if n != "nose")
#: roles t2f.human derives when a rig lacks them (neck: between the shoulders; spine: between
#: pelvis and neck; toes: in front of the ankles), so a rig is refused only without the others
DERIVABLE = ("spine", "neck", "l_toe", "r_toe")
REQUIRED = tuple(r for r in ROLES if r not in DERIVABLE)


def _sided(left: str, right: str, **both: tuple[str, ...] | str) -> dict[str, tuple[str, ...]]:
    """Role table from per-part name patterns with {s} for the side word (``left``/``right``)."""
    out: dict[str, tuple[str, ...]] = {}
    for part, names in both.items():
        names = (names,) if isinstance(names, str) else names
        if "{s}" in "".join(names):
            out[f"l_{part}"] = tuple(n.format(s=left) for n in names)
            out[f"r_{part}"] = tuple(n.format(s=right) for n in names)
        else:
            out[part] = names
    return out


def _known(conv: str) -> dict[str, tuple[str, ...]]:
    return {role: (name,) for role, name in HUMAN_NAME_MAPS[conv].items()}


@dataclass(frozen=True)
class RigFamily:
    name: str                                # a key, e.g. "mixamo"
    title: str                               # for messages and the README
    aliases: dict[str, tuple[str, ...]]      # role -> joint names, first found wins
    #: names of which at least one must be present (a family sharing most names with another)
    signature: tuple[str, ...] = ()


# Joint names per family (facts about each tool's naming; the first alias found is used).
FAMILIES: tuple[RigFamily, ...] = (
    RigFamily("bandai", "Bandai Namco motion dataset", _known("bandai"), ("joint_Root",)),
    RigFamily("iclone_cc", "iClone / Character Creator (CC_Base)", _known("iclone_cc"), ("CC_Base_Hip",)),
    RigFamily("cmu_cgspeed", "CMU mocap (cgspeed BVH)", _known("cmu_cgspeed"), ("Neck1", "LHipJoint")),
    RigFamily("cmu_max", "CMU mocap (3ds Max names)", _known("cmu_max"), ("LHipJoint", "lowerback")),
    RigFamily("xsens_mvn_bvh", "Xsens MVN (BVH export)", _sided(
        "Left", "Right", pelvis="Hips", spine=("Chest2", "Chest"), neck="Neck", head="Head",
        shoulder="{s}Shoulder", elbow="{s}Elbow", wrist="{s}Wrist", hip="{s}Hip", knee="{s}Knee",
        ankle="{s}Ankle", toe="{s}Toe"), ("Chest2", "Chest4", "RightCollar")),
    RigFamily("mixamo", "Mixamo (with or without the mixamorig: namespace)", _sided(
        "Left", "Right", pelvis="Hips", spine=("Spine1", "Spine"), neck="Neck", head="Head",
        shoulder="{s}Arm", elbow="{s}ForeArm", wrist="{s}Hand", hip="{s}UpLeg", knee="{s}Leg",
        ankle="{s}Foot", toe="{s}ToeBase")),
    RigFamily("unreal", "Unreal Engine mannequin (UE4 / UE5)", _sided(
        "l", "r", pelvis="pelvis", spine=("spine_02", "spine_03"), neck=("neck_01", "neck"), head="head",
        shoulder="upperarm_{s}", elbow="lowerarm_{s}", wrist="hand_{s}", hip="thigh_{s}", knee="calf_{s}",
        ankle="foot_{s}", toe="ball_{s}")),
    RigFamily("rokoko", "Rokoko (Newton)", _sided(
        "Left", "Right", pelvis="Hips", spine=("Spine2", "Spine3", "Spine1"), neck="Neck", head="Head",
        shoulder="{s}Arm", elbow="{s}ForeArm", wrist="{s}Hand", hip="{s}Thigh", knee="{s}Shin",
        ankle="{s}Foot", toe="{s}Toe")),
    RigFamily("xsens_mvn", "Xsens MVN (segment names)", _sided(
        "Left", "Right", pelvis="Pelvis", spine=("T8", "L3"), neck="Neck", head="Head",
        shoulder="{s}UpperArm", elbow="{s}ForeArm", wrist="{s}Hand", hip="{s}UpperLeg", knee="{s}LowerLeg",
        ankle="{s}Foot", toe="{s}Toe")),
    RigFamily("rigify", "Rigify / Blender human metarig", _sided(
        "L", "R", pelvis="spine", spine=("spine.002", "spine.001"), neck=("spine.004", "neck"),
        head=("spine.006", "head"), shoulder="upper_arm.{s}", elbow="forearm.{s}", wrist="hand.{s}",
        hip="thigh.{s}", knee="shin.{s}", ankle="foot.{s}", toe="toe.{s}"), ("spine.001", "upper_arm.L")),
    RigFamily("smpl", "SMPL / SMPL-H / SMPL-X (AMASS, HumanML3D)", _sided(
        "left", "right", pelvis="pelvis", spine=("spine2", "spine1"), neck="neck", head="head",
        shoulder=("{s}_shoulder", "{s[0]}_shoulder"), elbow=("{s}_elbow", "{s[0]}_elbow"),
        wrist=("{s}_wrist", "{s[0]}_wrist"), hip=("{s}_hip", "{s[0]}_hip"), knee=("{s}_knee", "{s[0]}_knee"),
        ankle=("{s}_ankle", "{s[0]}_ankle"), toe=("{s}_foot", "{s[0]}_foot"))),
    RigFamily("samp", "SAMP / AMP humanoid (sit_chair npz)", _known("samp"), ("torso",)),
)
FAMILY = {f.name: f for f in FAMILIES}

#: SMPL-family joint order (the first 22 are shared by SMPL, SMPL-H, SMPL-X and HumanML3D's
#: ``new_joints``; SMPL's 24 add the hands)
SMPL_JOINTS = ("pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
               "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar",
               "right_collar", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
               "left_wrist", "right_wrist", "left_hand", "right_hand")
#: joint counts of unnamed arrays read as SMPL order: HumanML3D / SMPL body (22), SMPL (24),
#: SMPL-H (52), SMPL-X (55)
SMPL_SIZES = (22, 24, 52, 55)

_NAMESPACE = re.compile(r"^.*[:|]")                       # mixamorig:Hips, Armature|Hips
_PREFIX = re.compile(r"^(mixamorig\d*_|def-|org-)", re.IGNORECASE)   # mixamorig_Hips, DEF-spine
_SEPARATORS = re.compile(r"[\s_.\-]+")


def normal_name(name: str) -> str:
    """A joint name without namespace or prefix, lower case, without separators."""
    n = _PREFIX.sub("", _NAMESPACE.sub("", name.strip()))
    return _SEPARATORS.sub("", n).lower()


def _norm_alias(alias: str) -> str:
    """An alias compared like a file's name (no namespace to drop: spine.002 -> spine002)."""
    return _SEPARATORS.sub("", alias).lower()


@dataclass(frozen=True)
class RoleMap:
    """A file's joints by role: ``index[role]`` is the position of the joint in the file's
    name list (roles the rig lacks are absent)."""
    family: RigFamily
    index: dict[str, int]

    @property
    def missing(self) -> tuple[str, ...]:
        return tuple(r for r in ROLES if r not in self.index)

    def name(self, role: str, names: list[str]) -> str:
        return names[self.index[role]]


def _match(family: RigFamily, keys: dict[str, int]) -> RoleMap:
    idx = {}
    for role, aliases in family.aliases.items():
        for a in aliases:
            if _norm_alias(a) in keys:
                idx[role] = keys[_norm_alias(a)]
                break
    return RoleMap(family, idx)


def _keys(names: list[str], skip: set[int]) -> dict[str, int]:
    """normal name -> index of its first joint (BVH End Sites, ``skip``, are never a role)."""
    keys: dict[str, int] = {}
    for i, n in enumerate(names):
        if i not in skip:
            keys.setdefault(normal_name(n), i)
    return keys


def resolve_roles(names: list[str], what: str = "skeleton", end_sites: tuple[int, ...] = ()) -> RoleMap:
    """Match joint ``names`` to the family that finds the most roles (earlier in FAMILIES on a
    tie); raise ValueError, one line, naming the missing roles and the names seen, when no
    family finds every REQUIRED role.  ``end_sites``: indices that are BVH End Sites (never a
    role)."""
    keys = _keys(names, set(end_sites))
    best: RoleMap | None = None
    for fam in FAMILIES:
        if fam.signature and not any(_norm_alias(s) in keys for s in fam.signature):
            continue
        m = _match(fam, keys)
        if best is None or len(m.index) > len(best.index):
            best = m
    assert best is not None
    lacking = [r for r in REQUIRED if r not in best.index]
    if lacking:
        shown = [n for i, n in enumerate(names) if i not in set(end_sites)]
        listed = ", ".join(shown[:24]) + (f", ... ({len(shown)} joints)" if len(shown) > 24 else "")
        raise ValueError(f"unknown human {what}: no rig has all the roles; the closest, "
                         f"{best.family.title}, lacks {', '.join(lacking)} (joints: {listed}); "
                         f"rigs read: {', '.join(f.name for f in FAMILIES)}")
    return best


def smpl_names(n_joints: int) -> list[str] | None:
    """SMPL-order names for an unnamed (T, J, 3) array of J in SMPL_SIZES (else None)."""
    if n_joints not in SMPL_SIZES:
        return None
    return [SMPL_JOINTS[i] if i < len(SMPL_JOINTS) else f"joint{i}" for i in range(n_joints)]
