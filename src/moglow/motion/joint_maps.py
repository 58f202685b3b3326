"""Which joint of one skeleton is which joint of another: built-in naming schemes and JSON maps.

Every scheme names joints in a shared vocabulary, ZEGGS's names (Hips, Spine .. Spine3, Neck,
Head, LeftShoulder, LeftArm, LeftForeArm, LeftHand, LeftHandIndex1 .., LeftUpLeg, LeftLeg,
LeftFoot, LeftToeBase, ...). BEAT and the GENEA 2020 skeleton use the same names; Mixamo
(`mixamorig:` prefix, three spine joints) and the GENEA 2022/2023 skeleton (`b_spine0`,
`b_l_wrist`, ...) are translated. A namespace prefix (`rig:Hips`) is ignored. Two skeletons map
joint to joint where their vocabulary names agree.

A JSON map is an object `{"SOURCE_JOINT": "TARGET_JOINT", ...}` and replaces the built-in ones.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from moglow.errors import RetargetError
from moglow.formats.jsonfile import read_json
from moglow.motion.skeleton import Skeleton

MAP_BYTES = 4 * 2**20  # a joint map names a few hundred joints
_SIDES = ("Left", "Right")
_FINGERS = ("Thumb", "Index", "Middle", "Ring", "Pinky")
_LIMBS = ("Shoulder", "Arm", "ForeArm", "Hand", "UpLeg", "Leg", "Foot", "ForeFoot", "ToeBase", "ToeBaseEnd")
_LIMB_ENDS = ("ForeArmEnd", "ArmEnd", "LegEnd", "UpLegEnd")

VOCABULARY = (
    ["Hips", "Spine", "Spine1", "Spine2", "Spine3", "Neck", "Neck1", "Head", "HeadEnd"]
    + [f"{side}{limb}" for side in _SIDES for limb in _LIMBS + _LIMB_ENDS]
    + [f"{side}Hand{finger}" for side in _SIDES for finger in _FINGERS if finger != "Thumb"]  # BEAT's metacarpals
    + [f"{side}Hand{finger}{k}" for side in _SIDES for finger in _FINGERS for k in range(1, 5)]
)
_IDENTITY = {name: name for name in VOCABULARY}

_MIXAMO = {"Hips": "Hips", "Spine": "Spine", "Spine1": "Spine2", "Spine2": "Spine3", "Neck": "Neck", "Head": "Head"}
_MIXAMO |= {"HeadTop_End": "HeadEnd"}
for _side in _SIDES:
    _MIXAMO |= {f"{_side}{limb}": f"{_side}{limb}" for limb in ("Shoulder", "Arm", "ForeArm", "Hand", "UpLeg", "Leg")}
    _MIXAMO |= {
        f"{_side}Foot": f"{_side}Foot",
        f"{_side}ToeBase": f"{_side}ToeBase",
        f"{_side}Toe_End": f"{_side}ToeBaseEnd",
    }
    _MIXAMO |= {f"{_side}Hand{f}{k}": f"{_side}Hand{f}{k}" for f in _FINGERS for k in range(1, 5)}

_GENEA = {"b_root": "Hips", "b_spine0": "Spine", "b_spine1": "Spine1", "b_spine2": "Spine2", "b_spine3": "Spine3"}
_GENEA |= {"b_neck0": "Neck", "b_head": "Head"}
for _side, _s in (("Left", "l"), ("Right", "r")):
    _GENEA |= {
        f"b_{_s}_{part}": f"{_side}{limb}"
        for part, limb in (
            ("shoulder", "Shoulder"),
            ("arm", "Arm"),
            ("forearm", "ForeArm"),
            ("wrist", "Hand"),
            ("upleg", "UpLeg"),
            ("leg", "Leg"),
            ("foot", "Foot"),
        )
    }

SCHEMES = {"ZEGGS": _IDENTITY, "BEAT": _IDENTITY, "Mixamo": _MIXAMO, "GENEA": _GENEA}
_MIXAMO_MARKS = ("mixamorig", "HeadTop_End", "LeftToe_End", "RightToe_End")


def _bare(name: str) -> str:
    """A joint name without its namespace prefix ('mixamorig:LeftArm' -> 'LeftArm')."""
    return name.rsplit(":", 1)[-1]


def detect_scheme(skeleton: Skeleton) -> tuple[str, dict[int, str]]:
    """The naming scheme that knows most of the skeleton's joints (Mixamo wherever its prefix
    or own names appear; BEAT over ZEGGS where BEAT's finger metacarpals do) and joint index
    -> vocabulary name for the joints it knows."""
    names = [_bare(n) for n in skeleton.names]
    mixamo = any(m in n for n in skeleton.names for m in _MIXAMO_MARKS)
    beat = any(n.endswith(("HandIndex", "HandPinky", "ForeFoot")) for n in names)
    candidates = ["Mixamo"] if mixamo else ["BEAT", "GENEA"] if beat else ["ZEGGS", "GENEA"]
    best, known = candidates[0], {}
    for scheme in candidates:
        found = {j: SCHEMES[scheme][n] for j, n in enumerate(names) if n in SCHEMES[scheme]}
        if len(found) > len(known):
            best, known = scheme, found
    return best, known


def describe_scheme(skeleton: Skeleton) -> str:
    """One line for `moglow inspect`: the naming scheme and which joints map through it."""
    scheme, known = detect_scheme(skeleton)
    if not known:
        return "no joint has a name of the ZEGGS, BEAT, Mixamo or GENEA skeletons; retarget it with a JSON map"
    missing = [n for j, n in enumerate(skeleton.names) if j not in known]
    unmapped = f"; not mapped: {', '.join(missing[:12])}{' ...' if len(missing) > 12 else ''}" if missing else ""
    return f"{scheme} names, {len(known)} of {skeleton.num_joints} joints map{unmapped}"


def load_map(path: str | os.PathLike) -> dict[str, str]:
    """A JSON map {source joint: target joint}; RetargetError naming the file for anything else,
    a source joint given twice included."""
    path = Path(path)

    def pairs(items):
        seen = {}
        for key, value in items:
            if key in seen:
                raise RetargetError(f"{path}: source joint {key!r} is mapped twice; map each joint once", field="map")
            seen[key] = value
        return seen

    try:
        data = read_json(
            path,
            RetargetError,
            "give a JSON object of source joint to target joint",
            MAP_BYTES,
            object_pairs_hook=pairs,
        )
    except RetargetError as err:
        err.field = "map"
        raise
    if not isinstance(data, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in data.items()):
        raise RetargetError(
            f'{path}: expected an object of joint names, {{"SOURCE_JOINT": "TARGET_JOINT", ...}}', field="map"
        )
    return data


def _is_ancestor(parents: np.ndarray, a: int, b: int) -> bool:
    """Whether joint a is a proper ancestor of joint b."""
    b = int(parents[b])
    while b >= 0:
        if b == a:
            return True
        b = int(parents[b])
    return False


def joint_map(
    source: Skeleton, target: Skeleton, custom: dict[str, str] | None = None, where: str = "the map"
) -> dict[int, int]:
    """Target joint index -> source joint index: from `custom` ({source name: target name}) if
    given, else where the two skeletons' vocabulary names agree (then equal names). RetargetError
    when nothing maps, a custom map names joints that do not exist or gives one target twice, or
    the map turns the hierarchy round (a cycle: a joint mapped above one it sits below)."""
    if custom is not None:
        unknown_s = [s for s in custom if s not in source.names]
        unknown_t = [t for t in custom.values() if t not in target.names]
        if unknown_s or unknown_t:
            parts = [f"source joints {unknown_s} do not exist in the take"] if unknown_s else []
            parts += [f"target joints {unknown_t} do not exist in the target"] if unknown_t else []
            raise RetargetError(f"{where}: {'; '.join(parts)}; use the names `moglow inspect` lists", field="map")
        taken: dict[str, str] = {}
        for s, t in custom.items():
            if t in taken:
                raise RetargetError(
                    f"{where}: target joint {t!r} is given twice (from {taken[t]!r} and {s!r}); map one joint onto it",
                    field="map",
                )
            taken[t] = s
        mapping = {target.index(t): source.index(s) for s, t in custom.items()}
    else:
        _, source_names = detect_scheme(source)
        _, target_names = detect_scheme(target)
        by_name = {v: j for j, v in source_names.items()}
        mapping = {j: by_name[v] for j, v in target_names.items() if v in by_name}
        exact = {n: j for j, n in enumerate(source.names)}
        used = set(mapping.values())
        for j, n in enumerate(target.names):
            if j not in mapping and n in exact and exact[n] not in used:
                mapping[j] = exact[n]
    if not mapping:
        raise RetargetError(
            f"{where}: no joint of the target ({', '.join(target.names[:5])}, ...) maps to a joint of the take "
            f"({', '.join(source.names[:5])}, ...); give a JSON map of source to target names with `map=MAP.json`",
            field="map",
        )
    items = sorted(mapping.items())
    for t1, s1 in items:
        for t2, s2 in items:
            if _is_ancestor(source.parents, s1, s2) and _is_ancestor(target.parents, t2, t1):
                raise RetargetError(
                    f"{where}: the map makes a cycle: {source.names[s1]} is above {source.names[s2]} in the take but "
                    f"{target.names[t1]} is below {target.names[t2]} in the target; map joints in hierarchy order",
                    field="map",
                )
    return mapping
