"""The wrist-camera render process (started by :class:`sim_backend.camera.RenderProcess`).

Usage (by the parent, not by hand): ``python -m sim_backend.render_worker ROBOT_URDF RENDERER``

It keeps a visual copy of the scene and answers framed pickles on stdin/stdout:
``("scene", [VisualBody, ...])`` rebuilds the bodies; ``("render", joints, poses, view, proj,
light, w, h, want_depth)`` poses the copy and renders; ``("quit",)`` ends it. (The EGL plugin
draws shadows from its third frame on whatever ``shadow`` says; lighting from the camera's own
direction keeps them out of sight.)
"""

from __future__ import annotations

import os
import pkgutil
import sys

import numpy as np

HIDDEN = (0.0, 0.0, -10.0)


def _look(vb) -> tuple:
    return (vb.urdf, vb.scale, vb.fixed, vb.rgba)


def main(argv: list[str]) -> int:
    robot_urdf, renderer_choice = argv[0], argv[1]
    # The protocol owns the original stdout; anything pybullet prints goes to stderr instead.
    out_fd = os.dup(1)
    os.dup2(2, 1)
    in_fd = sys.stdin.fileno()

    import pybullet as p
    import pybullet_data

    from sim_backend.camera import read_message, write_message

    client = p.connect(p.DIRECT)
    p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=client)
    renderer_name, renderer = "tiny", p.ER_TINY_RENDERER
    if renderer_choice in ("auto", "egl"):
        try:
            egl = pkgutil.get_loader("eglRenderer")
            plugin = -1
            if egl is not None:
                plugin = p.loadPlugin(egl.get_filename(), "_eglRendererPlugin", physicsClientId=client)
            if plugin >= 0:
                renderer_name, renderer = "egl", p.ER_BULLET_HARDWARE_OPENGL
        except Exception:  # noqa: BLE001 - any failure means: use TinyRenderer
            pass
    robot = p.loadURDF(robot_urdf, useFixedBase=True, physicsClientId=client)
    # Bodies are never removed: the EGL plugin leaves ghosts of removed bodies in later frames.
    # A body no longer in the scene is hidden under the floor and reused when one like it returns.
    bodies: dict[int, tuple[int, tuple]] = {}  # physics-side body id -> (local body id, look)
    spare: dict[tuple, list[int]] = {}
    write_message(out_fd, ("ready", renderer_name))
    while True:
        try:
            message = read_message(in_fd)
        except EOFError:
            break
        kind = message[0]
        if kind == "quit":
            break
        try:
            if kind == "scene":
                wanted = {vb.key: vb for vb in message[1]}
                for key in [k for k in bodies if k not in wanted or _look(wanted[k]) != bodies[k][1]]:
                    local, look = bodies.pop(key)
                    p.resetBasePositionAndOrientation(local, HIDDEN, [0, 0, 0, 1], physicsClientId=client)
                    spare.setdefault(look, []).append(local)
                for key, vb in wanted.items():
                    if key in bodies:
                        continue
                    look = _look(vb)
                    if spare.get(look):
                        local = spare[look].pop()
                    else:
                        local = p.loadURDF(vb.urdf, HIDDEN, globalScaling=vb.scale,
                                           useFixedBase=vb.fixed, physicsClientId=client)
                        if vb.rgba is not None:
                            p.changeVisualShape(local, -1, rgbaColor=vb.rgba, physicsClientId=client)
                    bodies[key] = (local, look)
                write_message(out_fd, ("ok", None))
            elif kind == "render":
                _, joints, poses, view, proj, light, w, h, want_depth = message
                for j, q in enumerate(joints):
                    p.resetJointState(robot, j, q, physicsClientId=client)
                for key, (pos, orn) in poses.items():
                    p.resetBasePositionAndOrientation(bodies[key][0], pos, orn, physicsClientId=client)
                img = p.getCameraImage(w, h, view, proj, renderer=renderer, shadow=0, lightDirection=light,
                                       flags=p.ER_NO_SEGMENTATION_MASK, physicsClientId=client)
                rgb = np.ascontiguousarray(np.asarray(img[2], dtype=np.uint8).reshape(h, w, 4)[:, :, :3])
                depth = np.asarray(img[3], dtype=np.float32).reshape(h, w) if want_depth else None
                write_message(out_fd, ("ok", (rgb, depth)))
            else:
                write_message(out_fd, ("error", f"unknown message {kind!r}"))
        except Exception as exc:  # noqa: BLE001 - report to the parent instead of dying
            write_message(out_fd, ("error", repr(exc)))
    p.disconnect(client)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
