"""An MJCF file before and after MuJoCo compiles it: what MuJoCo is handed, and what it says.

Before: the file and every ``<include file=...>`` it names, followed recursively, must be
regular files (a FIFO would block MuJoCo's reader, ``/dev/zero`` never end) within
:data:`MAX_MJCF_BYTES` together, and no attribute may hold NaN (MuJoCo would print a warning
of its own and compile it). After: the time step and the integrator are checked before any
use (a zero step divides by zero, a NaN one makes every duration "not a whole number").
MuJoCo's own messages are put in the user's words (:func:`mujoco_message`); the ones it
prints itself (``mju_warning``) are silenced: the testbed reads its warnings from the model's
data and reports them (:mod:`testbed.physics.mujoco_plant`).
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import mujoco

from testbed.config.validation import RANGES, number_text
from testbed.inputs import read_limited

MAX_MJCF_BYTES = 16 * 2**20  # a spacecraft model with its includes is kilobytes; meshes are not read here
_INCLUDE = re.compile(rb"""<include\b[^>]*?\bfile\s*=\s*["']([^"']*)["']""")
_NAN = re.compile(rb"""(\w+)\s*=\s*["'][^"']*\bnan\b""", re.IGNORECASE)
INTEGRATORS = {int(v): k.removeprefix("mjINT_") for k, v in mujoco.mjtIntegrator.__members__.items()}

mujoco.set_mju_user_warning(lambda text: None)  # read from mjData.warning instead (module docstring)


def check_source(path: Path, error) -> None:
    """Refuse (``error``, an exception class) what MuJoCo should not be handed: see the module
    docstring. Includes are resolved, as MuJoCo does, against the main file's folder."""
    todo, seen, total = [path], set(), 0
    while todo:
        p = todo.pop()
        what = "MJCF file" if p == path else f"MJCF include (of {path})"
        try:
            data = read_limited(p, what, MAX_MJCF_BYTES - total)
        except (FileNotFoundError, ValueError) as e:
            raise error(str(e)) from None
        total += len(data)
        nan = _NAN.search(data)
        if nan:
            line = data[:nan.start()].count(b"\n") + 1
            raise error(f"{p}: line {line}: {nan.group(1).decode(errors='replace')} holds NaN; give a number")
        for name in _INCLUDE.findall(data):
            include = path.parent / os.fsdecode(name)
            if include not in seen:
                seen.add(include)
                todo.append(include)


def check_options(model: mujoco.MjModel, path: Path, error) -> None:
    """The model's ``<option timestep integrator>`` fit the testbed's physics step range."""
    low, high, _ = RANGES["physics_dt"]
    dt = float(model.opt.timestep)
    if not (math.isfinite(dt) and low <= dt <= high):
        raise error(f'{path}: <option timestep="{number_text(dt)}"> must be a physics step in '
                    f"[{number_text(low)}, {number_text(high)}] s; give one, e.g. timestep=\"0.01\"")
    if int(model.opt.integrator) not in INTEGRATORS:
        raise error(f"{path}: <option integrator> {int(model.opt.integrator)} is none of "
                    f"{', '.join(INTEGRATORS.values())}")


_PHRASES = (  # MuJoCo's words -> the user's
    (r"mass and inertia of moving bodies must be larger than mjMINVAL",
     "a moving body has (almost) no mass or inertia; give every body of the bus and every wheel a positive "
     "mass and diaginertia"),
    (r"repeated name '([^']*)' in (\w+)", r"two \2 elements are named '\1'; give each its own name"),
    (r"unrecognized attribute: '([^']*)'", r"unknown attribute '\1'"),
    (r"invalid keyword: '([^']*)'", r"'\1' is not one of the values this attribute takes"),
)
_WHERE = re.compile(r"\s*Element (?:name '([^']*)', id \d+|'([^']*)'),? ?(?:line (\d+))?.*$")


def mujoco_message(text: str) -> str:
    """MuJoCo's compiler message on one line, in the user's words, with where it is."""
    text = " ".join(str(text).split())
    text = re.sub(r"^(XML Error: )?(Error: )?", "", text)
    where = _WHERE.search(text)
    place = ""
    if where:
        text = text[:where.start()]
        name, element, line = where.groups()
        place = " (" + ", ".join(x for x in (name and f"element '{name}'", element and f"a <{element}>",
                                              line and f"line {line}") if x) + ")"
    for pattern, words in _PHRASES:
        text = re.sub(pattern, words, text)
    return text.rstrip(". ") + place
