"""Writes the held-out objects' URDFs (``python -m sim_backend.objects.make_heldout``).

The held-out set is built once and never tuned on: no controller, network or threshold is
adjusted to it. It has the kinds of object seed 001's users and issue 15 name (a mug with a
handle, a tape roll, a dispenser, a screwdriver, a stapler, a marker, a wire clipper) and round
ones (a can, a puck), made of boxes and cylinders, coloured in parts so that each shows its
orientation (or, for the round ones, none). Sizes in metres; each fits the open Panda gripper
(about 6.5 cm) across the side it is grasped by.
"""

from __future__ import annotations

import math
from pathlib import Path

HERE = Path(__file__).parent


def _geometry(shape: tuple) -> str:
    kind, *size = shape
    if kind == "box":
        return f'<box size="{size[0]} {size[1]} {size[2]}"/>'
    return f'<cylinder radius="{size[0]}" length="{size[1]}"/>'  # axis along z


def _part(shape: tuple, xyz=(0, 0, 0), rpy=(0, 0, 0), rgba=(0.5, 0.5, 0.5, 1.0), name="part") -> str:
    origin = (f'<origin xyz="{xyz[0]:.4f} {xyz[1]:.4f} {xyz[2]:.4f}" '
              f'rpy="{rpy[0]:.4f} {rpy[1]:.4f} {rpy[2]:.4f}"/>')
    geometry = _geometry(shape)
    colour = " ".join(f"{c:.3f}" for c in rgba)
    return (f'    <visual>{origin}<geometry>{geometry}</geometry>'
            f'<material name="{name}"><color rgba="{colour}"/></material></visual>\n'
            f'    <collision>{origin}<geometry>{geometry}</geometry></collision>\n')


def urdf(name: str, mass: float, parts: list[str]) -> str:
    return (f'<?xml version="1.0"?>\n<robot name="{name}">\n  <link name="base">\n'
            f'    <inertial><origin xyz="0 0 0"/><mass value="{mass}"/>'
            '<inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0002"/></inertial>\n'
            + "".join(parts) + "  </link>\n</robot>\n")


LYING = (0.0, math.pi / 2, 0.0)  # a cylinder's axis along x


def objects() -> dict[str, tuple[float, list[str]]]:
    blue, white, grey, black = ((0.15, 0.35, 0.8, 1), (0.92, 0.92, 0.9, 1),
                                (0.55, 0.55, 0.58, 1), (0.1, 0.1, 0.1, 1))
    ring = []
    for i in range(14):  # the tape roll: a ring of segments, outer radius 3 cm, wall 1.1 cm
        a = 2 * math.pi * i / 14
        ring.append(_part(("box", 0.011, 0.0145, 0.025), (0.0245 * math.cos(a), 0.0245 * math.sin(a), 0.0125),
                          (0, 0, a), (0.85, 0.8, 0.55, 1), f"tape{i}"))
    return {
        "mug_blue": (0.15, [
            _part(("cylinder", 0.028, 0.075), (0, 0, 0.0375), rgba=blue, name="body"),
            _part(("box", 0.022, 0.012, 0.045), (0.037, 0, 0.04), rgba=blue, name="handle"),
            _part(("cylinder", 0.022, 0.002), (0, 0, 0.0755), rgba=white, name="inside")]),
        "tape_roll": (0.08, ring),
        "dispenser": (0.2, [
            _part(("box", 0.05, 0.075, 0.09), (0, 0, 0.045), rgba=(0.9, 0.9, 0.95, 1), name="bottle"),
            _part(("box", 0.05, 0.02, 0.03), (0, 0.0275, 0.105), rgba=(0.2, 0.6, 0.3, 1), name="pump"),
            _part(("box", 0.012, 0.035, 0.012), (0, 0.05, 0.115), rgba=(0.2, 0.6, 0.3, 1), name="nozzle")]),
        "screwdriver": (0.07, [
            _part(("cylinder", 0.014, 0.1), (-0.04, 0, 0.014), LYING, (0.85, 0.15, 0.1, 1), "handle"),
            _part(("cylinder", 0.0035, 0.08), (0.05, 0, 0.014), LYING, grey, "shaft"),
            _part(("box", 0.02, 0.002, 0.0069), (0.092, 0, 0.014), rgba=grey, name="tip")]),
        "stapler": (0.25, [
            _part(("box", 0.15, 0.04, 0.02), (0, 0, 0.01), rgba=black, name="base"),
            _part(("box", 0.14, 0.034, 0.025), (0.004, 0, 0.0325), rgba=(0.75, 0.1, 0.15, 1), name="top"),
            _part(("box", 0.02, 0.034, 0.004), (0.066, 0, 0.047), rgba=grey, name="head")]),
        "marker": (0.03, [
            _part(("cylinder", 0.009, 0.1), (-0.015, 0, 0.009), LYING, white, "barrel"),
            _part(("cylinder", 0.0095, 0.035), (0.0525, 0, 0.009), LYING, (0.1, 0.6, 0.2, 1), "cap")]),
        "wire_clipper": (0.12, [
            _part(("box", 0.1, 0.012, 0.012), (-0.03, 0.015, 0.006), (0, 0, 0.12), (0.95, 0.75, 0.1, 1),
                  "grip1"),
            _part(("box", 0.1, 0.012, 0.012), (-0.03, -0.015, 0.006), (0, 0, -0.12), (0.95, 0.75, 0.1, 1),
                  "grip2"),
            _part(("box", 0.045, 0.022, 0.012), (0.04, 0, 0.006), rgba=grey, name="jaws")]),
        "can": (0.2, [
            _part(("cylinder", 0.028, 0.1), (0, 0, 0.05), rgba=(0.75, 0.75, 0.78, 1), name="can"),
            _part(("cylinder", 0.0285, 0.05), (0, 0, 0.05), rgba=(0.8, 0.2, 0.2, 1), name="label"),
            _part(("cylinder", 0.024, 0.002), (0, 0, 0.1005), rgba=grey, name="lid")]),
        "puck": (0.1, [
            _part(("cylinder", 0.028, 0.022), (0, 0, 0.011), rgba=(0.2, 0.2, 0.25, 1), name="puck"),
            _part(("cylinder", 0.018, 0.001), (0, 0, 0.0225), rgba=(0.9, 0.5, 0.1, 1), name="ring")]),
    }


def development_objects() -> dict[str, tuple[float, list[str]]]:
    """Objects to develop and test with, not held out: a spool (round: a ring with a core)."""
    ring = [_part(("box", 0.008, 0.013, 0.03), (0.022 * math.cos(a), 0.022 * math.sin(a), 0.015), (0, 0, a),
                  (0.3, 0.25, 0.7, 1), f"flange{i}")
            for i, a in enumerate(2 * math.pi * k / 12 for k in range(12))]
    return {"spool": (0.06, ring + [_part(("cylinder", 0.011, 0.03), (0, 0, 0.015), rgba=(0.9, 0.9, 0.85, 1),
                                          name="core")])}


def main() -> None:
    for name, (mass, parts) in {**objects(), **development_objects()}.items():
        (HERE / f"{name}.urdf").write_text(urdf(name, mass, parts))


if __name__ == "__main__":
    main()
