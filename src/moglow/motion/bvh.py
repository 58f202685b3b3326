"""BVH files in and out: `read_bvh`/`parse_bvh` -> Motion, `format_bvh`/`write_bvh` <- Motion.

Any hierarchy is accepted: several roots, per-joint channel lists in any order, position
channels on any joint (read: they replace that joint's OFFSET; written: with an OFFSET of
0 on their axes, see skeleton.py), 0 to 3 rotation
channels (a missing axis is a zero angle), End Sites, tabs or spaces, CRLF, scientific
notation. The MOTION block is parsed in one `np.loadtxt` call and converted to quaternions
with one `euler_to_quat` call per rotation order; the writer mirrors this. Malformed files
raise `BVHError` naming the file, the line and the problem.
"""

from __future__ import annotations

import io
import os
import re
import warnings
from dataclasses import dataclass
from decimal import Decimal
from pathlib import Path

import numpy as np

from moglow.errors import BVHError
from moglow.formats.atomic import atomic_path
from moglow.formats.reading import read_bytes
from moglow.motion.rotations import (
    TAIT_BRYAN_ORDERS,
    euler_continuous,
    euler_to_quat,
    middle_angle_extent,
    quat_to_euler,
)
from moglow.motion.skeleton import POSITION_CHANNELS, ROTATION_CHANNELS, Motion, Skeleton

_CANONICAL = {name.lower(): name for name in POSITION_CHANNELS + ROTATION_CHANNELS}
_AXIS = {"X": 0, "Y": 1, "Z": 2}
_FRAMES = re.compile(r"Frames:\s*(\S+)$")
_FRAME_TIME = re.compile(r"Frame\s+Time:\s*(\S+)$")
_VALUE_FORMAT = "%.6f"  # BVH units and degrees: 5e-7 worst-case error, within the 1e-6 round trip
MAX_VALUE = 1e6  # the largest OFFSET or channel value read (BVH units or degrees): 10 km in cm
MIN_FRAME_TIME, MAX_FRAME_TIME = 1e-4, 10.0  # seconds: 10000 to 0.1 frames per second
SAFE_MIDDLE_DEGREES = 60.0  # a joint whose middle angle stays within this keeps its order
_WORTH_SWITCHING_DEGREES = 5.0  # another order must keep it this much farther from +-90


def read_bvh(path: str | os.PathLike) -> Motion:
    """Read a BVH file (lengths in its own units, angles converted to quaternions)."""
    path = Path(path)
    data = read_bytes(path, BVHError, what="BVH file")
    return parse_bvh(data.decode("utf-8", errors="replace"), str(path))


def parse_bvh(text: str, source: str = "<string>") -> Motion:
    """Parse BVH text; `source` names the file in error messages.

    fps is 1 / Frame Time, or the integer N when the Frame Time is 1/N rounded to the digits
    written (0.016667 gives 60, not 59.9988; see `_fps`).
    """
    text = text.removeprefix("\ufeff")  # a byte-order mark, as some Windows exporters write
    if not text or text.isspace():
        raise BVHError(f"{source}: the file is empty; expected a BVH file starting with HIERARCHY")
    lines = text.splitlines()
    motion_at = next((i for i, line in enumerate(lines) if line.strip() == "MOTION"), None)
    header = _HierarchyParser(lines[: len(lines) if motion_at is None else motion_at], source)
    skeleton = header.parse()
    if motion_at is None:
        raise BVHError(
            f"{source}: line {len(lines)}: no MOTION section after the hierarchy; the file is "
            "truncated or not a BVH file"
        )
    fps, num_frames, data_at = _parse_motion_header(lines, motion_at, source)
    values = _parse_frames(lines, data_at, num_frames, header.column_names, source)
    rotations, positions = _channels_to_pose(skeleton, values)
    return Motion(skeleton, fps, rotations, positions)


_WARNED_RENAMES: set[tuple[str, ...]] = set()  # skeletons (joint names) whose renaming was announced


def format_bvh(motion: Motion, source: str = "BVH output", safe_degrees: float = SAFE_MIDDLE_DEGREES) -> str:
    """BVH text of `motion` with its skeleton's channel layout, values to 6 decimals.

    Joints without position channels are written with their OFFSET (their `positions` are
    not stored); an axis with a position channel gets an OFFSET of 0, so that readers that
    add the OFFSET to the channels (three.js) agree with those that replace it (Blender).
    Rotations with fewer than 3 channels keep only the listed axes. A joint whose middle
    Euler angle passes `safe_degrees` (of 90, gimbal lock) in the take is written in the
    order that keeps it farthest from 90 (`safest_orders`; 90 keeps every order). Angles are
    continuous and re-centred by whole turns (`_pose_to_channels`). Joint names are written
    as `written_joint_names` gives them (no whitespace); the first time a skeleton's names
    change, a UserWarning naming `source` lists them.
    """
    bad = ~(np.isfinite(motion.rotations).all(axis=-1) & np.isfinite(motion.positions).all(axis=-1))
    if bad.any():
        t, j = np.argwhere(bad)[0]
        raise BVHError(
            f"cannot write a BVH: frame {t}, joint {motion.skeleton.names[j]} has a non-finite rotation "
            "or position; fix the motion first"
        )
    skeleton = with_rotation_orders(motion.skeleton, safest_orders(motion, safe_degrees))
    motion = Motion(skeleton, motion.fps, motion.rotations, motion.positions)
    order = _preorder(skeleton.parents)
    names = written_joint_names(skeleton.names)
    renamed = [f"'{a}' -> '{b}'" for a, b in zip(skeleton.names, names) if a != b]
    if renamed and tuple(skeleton.names) not in _WARNED_RENAMES:
        _WARNED_RENAMES.add(tuple(skeleton.names))
        warnings.warn(
            f"{source}: joint names with whitespace are written with '_' in its place (three.js's "
            f"BVHLoader keeps only a name's first word): {', '.join(renamed)}",
            UserWarning,
            stacklevel=2,
        )
    lines = ["HIERARCHY"] + _format_hierarchy(skeleton, names, order)
    lines += ["MOTION", f"Frames: {motion.num_frames}", f"Frame Time: {float(1.0 / motion.fps)!r}"]
    buffer = io.StringIO()
    np.savetxt(buffer, _pose_to_channels(motion, order), fmt=_VALUE_FORMAT, delimiter=" ")
    return "\n".join(lines) + "\n" + buffer.getvalue()


def safest_orders(motion: Motion, safe_degrees: float = SAFE_MIDDLE_DEGREES) -> list[str]:
    """(J,) Euler order to write each joint in ('' for joints without rotation channels).

    A joint with all three rotation channels keeps its order while its middle angle stays
    within `safe_degrees` over the whole take (so ordinary files keep their layout); past
    that it takes, of the six Tait-Bryan orders, the one whose largest |middle angle| over
    the take is smallest, if that is at least 5 degrees smaller. Joints with fewer channels
    or a proper order (ZXZ) keep theirs. Vectorised over frames and joints.
    """
    skeleton = motion.skeleton
    current = [skeleton.rotation_order(j) for j in range(skeleton.num_joints)]
    extent = middle_angle_extent(motion.rotations)  # (6, J) degrees
    best = extent.argmin(axis=0)
    chosen = []
    for j, order in enumerate(current):
        if order not in TAIT_BRYAN_ORDERS:
            chosen.append(order)
            continue
        now = extent[TAIT_BRYAN_ORDERS.index(order), j]
        switch = now > safe_degrees and now - extent[best[j], j] >= _WORTH_SWITCHING_DEGREES
        chosen.append(TAIT_BRYAN_ORDERS[best[j]] if switch else order)
    return chosen


def with_rotation_orders(skeleton: Skeleton, orders: list[str]) -> Skeleton:
    """`skeleton` with joint j's rotation channels in `orders[j]`, in the same columns as
    before (position channels stay where they are); orders of other lengths are ignored."""
    channels = []
    for j, order in enumerate(orders):
        names = list(skeleton.channels[j])
        slots = [i for i, name in enumerate(names) if name in ROTATION_CHANNELS]
        if len(order) == len(slots) == 3:
            for i, axis in zip(slots, order, strict=True):
                names[i] = f"{axis}rotation"
        channels.append(tuple(names))
    return Skeleton(skeleton.names, skeleton.parents, skeleton.offsets, channels, skeleton.end_sites)


def written_joint_names(names: list[str]) -> list[str]:
    """Joint names as moglow writes them in BVH: each run of whitespace in a name becomes '_'
    ('Left Arm' -> 'Left_Arm'; readers such as three.js's BVHLoader keep only the first word),
    with '_2', '_3', ... added where that would repeat another joint's name. Names without
    whitespace are kept. The same names always give the same written names."""
    written, taken = [], {n for n in names if "_".join(n.split()) == n}
    for name in names:
        new = "_".join(name.split())
        if new != name:
            base, k = new, 2
            while new in taken:
                new, k = f"{base}_{k}", k + 1
            taken.add(new)
        written.append(new)
    return written


def write_bvh(motion: Motion, path: str | os.PathLike) -> None:
    """Write `motion` to `path` atomically (`moglow.formats.atomic`)."""
    path = Path(path)
    text = format_bvh(motion, source=str(path))
    try:
        with atomic_path(path) as tmp, open(tmp, "x", encoding="utf-8", newline="\n") as f:
            f.write(text)
    except OSError as err:
        raise BVHError(
            f"{path}: cannot write the file ({err.strerror}); check that the folder exists and is writable"
        ) from None


# ----------------------------------------------------------------------------- hierarchy


class _HierarchyParser:
    """Parser of the HIERARCHY section over (token, line number) pairs."""

    def __init__(self, lines: list[str], source: str):
        self.source = source
        self.tokens = [(tok, n + 1) for n, line in enumerate(lines) for tok in line.split()]
        self.last_line = max(len(lines), 1)
        self.at = 0
        self.names: list[str] = []
        self.parents: list[int] = []
        self.offsets: list[list[float]] = []
        self.channels: list[tuple[str, ...]] = []
        self.end_sites: dict[int, list[float]] = {}
        self.column_names: list[str] = []  # "Joint Channel" per MOTION column, for messages
        self.first_line: dict[str, int] = {}

    def fail(self, line: int, problem: str) -> BVHError:
        return BVHError(f"{self.source}: line {line}: {problem}")

    def next(self, expected: str) -> tuple[str, int]:
        if self.at >= len(self.tokens):
            raise self.fail(self.last_line, f"the file ends where {expected} was expected (truncated file?)")
        self.at += 1
        return self.tokens[self.at - 1]

    def peek(self) -> str | None:
        return self.tokens[self.at][0] if self.at < len(self.tokens) else None

    def expect(self, word: str) -> int:
        tok, line = self.next(f"'{word}'")
        if tok != word:
            raise self.fail(line, f"expected '{word}', found '{tok}'")
        return line

    def parse(self) -> Skeleton:
        self.expect("HIERARCHY")
        if self.peek() != "ROOT":
            tok, line = self.next("ROOT")
            raise self.fail(line, f"expected 'ROOT' after HIERARCHY, found '{tok}'")
        while self.peek() == "ROOT":
            self.tree()
        if self.peek() is not None:
            tok, line = self.tokens[self.at]
            raise self.fail(line, f"unexpected '{tok}' after the last joint (a '}}' too many, or MOTION missing?)")
        if not self.column_names:
            raise self.fail(self.last_line, "no joint has CHANNELS: there is nothing to animate")
        return Skeleton(self.names, np.array(self.parents), np.array(self.offsets), self.channels, self.end_sites)

    def tree(self) -> None:
        """A ROOT and every joint below it, with a stack of the open joints instead of
        recursion, so that any depth parses (a chain of 100000 joints as well as 10)."""
        open_joints = [self.joint_header(parent=-1)]  # (index, name, line of its keyword)
        while open_joints:
            index, name, line = open_joints[-1]
            tok = self.peek()
            if tok == "JOINT":
                open_joints.append(self.joint_header(parent=index))
            elif tok == "End":
                self.end_site(index, name)
            elif tok == "}":
                self.next("'}'")
                open_joints.pop()
            elif tok is None:
                raise self.fail(self.last_line, f"missing '}}' closing joint '{name}' (opened on line {line})")
            else:
                tok, bad_line = self.next("JOINT, End Site or '}'")
                raise self.fail(bad_line, f"expected JOINT, End Site or '}}' in joint '{name}', found '{tok}'")

    def joint_header(self, parent: int) -> tuple[int, str, int]:
        """ROOT or JOINT, its name, '{', OFFSET and CHANNELS: (index, name, line)."""
        keyword, line = self.next("ROOT or JOINT")
        name_parts = []
        while self.at < len(self.tokens) and self.tokens[self.at][1] == line and self.peek() != "{":
            name_parts.append(self.next("a name")[0])
        name = " ".join(name_parts)
        if not name:
            raise self.fail(line, f"{keyword} without a joint name")
        if name in self.first_line:
            raise self.fail(
                line, f"joint name '{name}' is used twice (first on line {self.first_line[name]}); rename one"
            )
        self.first_line[name] = line
        index = len(self.names)
        self.names.append(name)
        self.parents.append(parent)
        self.expect("{")
        self.offsets.append(self.offset(name))
        self.channels.append(self.channel_list(name) if self.peek() == "CHANNELS" else ())
        return index, name, line

    def offset(self, owner: str) -> list[float]:
        line = self.expect("OFFSET")
        values = []
        for _ in range(3):
            tok, tok_line = self.next("an OFFSET value")
            if tok_line != line:
                raise self.fail(line, f"OFFSET of '{owner}' needs 3 numbers")
            values.append(self.number(tok, line, f"OFFSET of '{owner}'"))
        return values

    def number(self, tok: str, line: int, what: str) -> float:
        try:
            value = float(tok)
        except ValueError:
            raise self.fail(line, f"{what}: '{tok}' is not a number") from None
        if not np.isfinite(value) or abs(value) > MAX_VALUE:
            raise self.fail(line, f"{what}: '{tok}' is not a finite number within +-{MAX_VALUE:g}")
        return value

    def channel_list(self, owner: str) -> tuple[str, ...]:
        line = self.expect("CHANNELS")
        count_tok, _ = self.next("the channel count")
        if not count_tok.isdigit():
            raise self.fail(line, f"CHANNELS of '{owner}': count '{count_tok}' is not a whole number")
        names = []
        while self.at < len(self.tokens) and self.tokens[self.at][1] == line:
            tok = self.next("a channel name")[0]
            if tok.lower() not in _CANONICAL:
                raise self.fail(
                    line,
                    f"unknown channel name '{tok}' in joint '{owner}'; expected one of "
                    + ", ".join(POSITION_CHANNELS + ROTATION_CHANNELS),
                )
            names.append(_CANONICAL[tok.lower()])
        if len(names) != int(count_tok):
            raise self.fail(line, f"CHANNELS of '{owner}' says {count_tok} but lists {len(names)} channel names")
        if len(set(names)) != len(names):  # distinct rotation axes are always a BVH order
            raise self.fail(line, f"CHANNELS of '{owner}' repeat a channel ({' '.join(names)}); list each once")
        self.column_names += [f"{owner} {c}" for c in names]
        return tuple(names)

    def end_site(self, index: int, owner: str) -> None:
        line = self.expect("End")
        self.expect("Site")
        if index in self.end_sites:
            raise self.fail(line, f"joint '{owner}' has a second End Site; keep one")
        self.expect("{")
        self.end_sites[index] = self.offset(f"End Site of '{owner}'")
        self.expect("}")


# ----------------------------------------------------------------------------- motion block


def _parse_motion_header(lines: list[str], motion_at: int, source: str) -> tuple[float, int, int]:
    """(fps, frame count, index of the first frame line) from the lines after MOTION."""
    at = motion_at + 1
    fields = []
    for pattern, label in ((_FRAMES, "Frames: N"), (_FRAME_TIME, "Frame Time: SECONDS")):
        while at < len(lines) and not lines[at].strip():
            at += 1
        match = pattern.match(lines[at].strip()) if at < len(lines) else None
        if match is None:
            where = f"line {at + 1}" if at < len(lines) else f"line {len(lines)}"
            raise BVHError(f"{source}: {where}: expected '{label}' after MOTION (truncated file?)")
        fields.append((match.group(1), at + 1))
        at += 1
    (frames_tok, frames_line), (time_tok, time_line) = fields
    if not frames_tok.isdigit():
        raise BVHError(f"{source}: line {frames_line}: Frames '{frames_tok}' is not a whole number")
    try:
        frame_time = float(time_tok)
    except ValueError:
        raise BVHError(f"{source}: line {time_line}: Frame Time '{time_tok}' is not a number") from None
    if not MIN_FRAME_TIME <= frame_time <= MAX_FRAME_TIME:  # NaN fails too
        raise BVHError(
            f"{source}: line {time_line}: Frame Time must be {MIN_FRAME_TIME:g} to {MAX_FRAME_TIME:g} seconds "
            f"({1 / MAX_FRAME_TIME:g} to {1 / MIN_FRAME_TIME:g} frames per second), got '{time_tok}'"
        )
    return _fps(time_tok, frame_time), int(frames_tok), at


def _fps(token: str, frame_time: float) -> float:
    """Frames per second: the integer N if `token` is 1/N rounded to its written digits and
    within 0.1% of it (0.016667 -> 60), else 1 / frame_time (0.03 -> 33.33)."""
    whole = round(1.0 / frame_time)
    resolution = 0.5 * 10.0 ** Decimal(token).as_tuple().exponent
    if whole > 0 and abs(1.0 / whole - frame_time) <= resolution and abs(whole * frame_time - 1.0) < 1e-3:
        return float(whole)
    return 1.0 / frame_time


def _parse_frames(lines: list[str], data_at: int, num_frames: int, columns: list[str], source: str) -> np.ndarray:
    """(num_frames, C) channel values from lines[data_at:], checked row by row."""
    rows = lines[data_at:]
    width = len(columns)
    if not any(row.strip() for row in rows):
        values = np.zeros((0, width))
    else:
        try:
            values = np.loadtxt(rows, dtype=np.float64, comments=None, ndmin=2)
        except ValueError as err:
            _raise_row_error(rows, data_at, columns, source)
            raise BVHError(f"{source}: line {data_at + 1}: cannot read the frames ({err})") from None
    if values.shape[1] != width:
        raise BVHError(
            f"{source}: line {_line_of_row(rows, data_at, 0)}: frame rows have {values.shape[1]} values "
            f"but the CHANNELS of the hierarchy add up to {width}"
        )
    bad = ~(np.abs(values) <= MAX_VALUE)  # NaN and inf too
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise BVHError(
            f"{source}: line {_line_of_row(rows, data_at, r)}: value {c + 1} ({columns[c]}) is "
            f"{values[r, c]}; every channel value must be a finite number within +-{MAX_VALUE:g}"
        )
    if len(values) < num_frames:
        raise BVHError(
            f"{source}: line {len(lines)}: the file ends after {len(values)} of the {num_frames} frames "
            "that 'Frames:' announces (truncated file?); fix the Frames count or the data"
        )
    if len(values) > num_frames:
        raise BVHError(
            f"{source}: line {_line_of_row(rows, data_at, num_frames)}: 'Frames: {num_frames}' but the "
            f"file has {len(values)} frame rows; fix the Frames count"
        )
    return values


def _line_of_row(rows: list[str], data_at: int, r: int) -> int:
    """1-based file line of frame row r (blank lines skipped, as np.loadtxt does)."""
    return data_at + [i for i, row in enumerate(rows) if row.strip()][r] + 1


def _raise_row_error(rows: list[str], data_at: int, columns: list[str], source: str) -> None:
    """Raise a BVHError for the first row with a wrong value count or a non-number (slow path)."""
    last = max((i for i, row in enumerate(rows) if row.strip()), default=-1)
    for i, row in enumerate(rows):
        tokens = row.split()
        if not tokens:
            continue
        if len(tokens) != len(columns):
            hint = " (truncated file?)" if i == last else ""
            raise BVHError(
                f"{source}: line {data_at + i + 1}: frame row has {len(tokens)} values, expected "
                f"{len(columns)} (the sum of the CHANNELS counts){hint}"
            )
        for col, tok in enumerate(tokens):
            try:
                float(tok)
            except ValueError:
                raise BVHError(
                    f"{source}: line {data_at + i + 1}: value {col + 1} ({columns[col]}) '{tok}' is not a number"
                ) from None


# ----------------------------------------------------------------------------- channel layout


@dataclass
class _Layout:
    """Where each joint's channels sit in a frame row.

    Position channels: joints, axes, columns (N,) each. Rotations: per full Euler order, the
    joints (G,) and their angle columns (G, 3), -1 for an axis without a channel.
    """

    pos_joints: np.ndarray
    pos_axes: np.ndarray
    pos_columns: np.ndarray
    rotation_groups: dict[str, tuple[np.ndarray, np.ndarray]]
    width: int


def _layout(skeleton: Skeleton, order: list[int]) -> _Layout:
    """Channel layout of `skeleton` with joints written in `order`."""
    pos, groups, column = [], {}, 0
    for j in order:
        rot_columns = {}
        for name in skeleton.channels[j]:
            if name in POSITION_CHANNELS:
                pos.append((j, _AXIS[name[0]], column))
            else:
                rot_columns[name[0]] = column
            column += 1
        if rot_columns:
            axes = "".join(rot_columns)
            full = axes + "".join(a for a in "XYZ" if a not in axes)
            groups.setdefault(full, []).append((j, [rot_columns.get(a, -1) for a in full]))
    pos_arr = np.array(pos, dtype=np.int64).reshape(-1, 3)
    rotation_groups = {
        full: (np.array([j for j, _ in members]), np.array([cols for _, cols in members]))
        for full, members in groups.items()
    }
    return _Layout(pos_arr[:, 0], pos_arr[:, 1], pos_arr[:, 2], rotation_groups, column)


def _channels_to_pose(skeleton: Skeleton, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T, C) channel values (file order) -> rotations (T, J, 4), positions (T, J, 3)."""
    layout = _layout(skeleton, list(range(skeleton.num_joints)))
    T, J = len(values), skeleton.num_joints
    positions = np.repeat(skeleton.offsets[None], T, axis=0)
    positions[:, layout.pos_joints, layout.pos_axes] = values[:, layout.pos_columns]
    rotations = np.zeros((T, J, 4))
    rotations[..., 3] = 1.0
    for full, (joints, columns) in layout.rotation_groups.items():
        angles = values[:, np.maximum(columns, 0)]
        angles[:, columns < 0] = 0.0  # an axis without a channel
        rotations[:, joints] = euler_to_quat(angles, full)
    return rotations, positions


def _pose_to_channels(motion: Motion, order: list[int]) -> np.ndarray:
    """Motion -> (T, C) channel values with joints in `order`; Euler angles (degrees)
    continuous in time (`euler_continuous`: no 180-degree flips, no whole-turn jumps), each
    channel then shifted by whole turns so that the middle of its range over the take lies in
    [-180, 180]: a constant shift changes no pose and no in-between, and keeps values within
    180 degrees plus half of what the joint really turns through."""
    layout = _layout(motion.skeleton, order)
    values = np.zeros((motion.num_frames, layout.width))
    values[:, layout.pos_columns] = motion.positions[:, layout.pos_joints, layout.pos_axes]
    for full, (joints, columns) in layout.rotation_groups.items():
        present = columns >= 0
        angles = euler_continuous(quat_to_euler(motion.rotations[:, joints], full), full, flip=present.all(axis=1))
        if len(angles):
            angles -= 360.0 * np.rint((angles.max(axis=0) + angles.min(axis=0)) / 720.0)
        values[:, columns[present]] = angles[:, present]
    return values


def _preorder(parents: np.ndarray) -> list[int]:
    """Joints in depth-first order (children in index order); the identity for file order."""
    children: list[list[int]] = [[] for _ in parents]
    roots = []
    for j, p in enumerate(parents):
        (children[p] if p >= 0 else roots).append(j)
    order, stack = [], roots[::-1]
    while stack:
        j = stack.pop()
        order.append(j)
        stack.extend(children[j][::-1])
    return order


def _format_hierarchy(skeleton: Skeleton, names: list[str], order: list[int]) -> list[str]:
    """HIERARCHY lines (tab indented) for joints in depth-first `order`, called `names`."""
    depth = np.zeros(skeleton.num_joints, dtype=np.int64)
    lines: list[str] = []
    open_depths: list[int] = []
    for j in order:
        p = skeleton.parents[j]
        depth[j] = 0 if p < 0 else depth[p] + 1
        while open_depths and open_depths[-1] >= depth[j]:
            lines.append("\t" * open_depths.pop() + "}")
        pad = "\t" * depth[j]
        lines += [
            f"{pad}{'ROOT' if p < 0 else 'JOINT'} {names[j]}",
            f"{pad}{{",
            f"{pad}\tOFFSET {_numbers(_written_offset(skeleton, j))}",
            f"{pad}\tCHANNELS {len(skeleton.channels[j])} {' '.join(skeleton.channels[j])}".rstrip(),
        ]
        if j in skeleton.end_sites:
            lines += [
                f"{pad}\tEnd Site",
                f"{pad}\t{{",
                f"{pad}\t\tOFFSET {_numbers(skeleton.end_sites[j])}",
                f"{pad}\t}}",
            ]
        open_depths.append(int(depth[j]))
    lines += ["\t" * d + "}" for d in reversed(open_depths)]
    return lines


def _written_offset(skeleton: Skeleton, j: int) -> np.ndarray:
    """Joint j's OFFSET as written: 0 on every axis with a position channel, which carries
    the position. Blender replaces the OFFSET with the channels and three.js adds the two;
    with 0 both read what moglow reads (see skeleton.py)."""
    offset = skeleton.offsets[j].copy()
    offset[[_AXIS[c[0]] for c in skeleton.channels[j] if c in POSITION_CHANNELS]] = 0.0
    return offset


def _numbers(values: np.ndarray) -> str:
    """Shortest decimal strings that read back exactly (no exponent)."""
    return " ".join(np.format_float_positional(float(v), trim="0") for v in values)
