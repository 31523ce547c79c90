"""What every benchmark reports alongside its figures."""

from __future__ import annotations

import json
import platform
from importlib.metadata import PackageNotFoundError, version


def machine_description() -> str:
    """CPU model and count, Python, torch and pybullet versions, OS: enough to compare runs."""
    cpu = platform.processor() or "unknown CPU"
    try:
        with open("/proc/cpuinfo") as f:
            names = [line.split(":", 1)[1].strip() for line in f if line.startswith("model name")]
        if names:
            cpu = f"{names[0]} x {len(names)}"
    except OSError:
        pass
    packages = []
    for name in ("torch", "pybullet"):
        try:
            packages.append(f"{name} {version(name)}")
        except PackageNotFoundError:
            pass
    return (f"{cpu}, Python {platform.python_version()}, {', '.join(packages)}, "
            f"{platform.system()} {platform.release()}")


def write_json(path: str | None, results: dict) -> None:
    if path:
        with open(path, "w") as f:
            json.dump(results, f, indent=2)


def start_server(data_dir: str, env: dict[str, str], prog: str):
    """A ``cobot serve`` (:class:`server.process.ServerProcess`) on ``data_dir``, started and
    healthy; exits the benchmark ``prog`` with the server's log if it does not start."""
    from server.process import ServerProcess

    server = ServerProcess(data_dir, env)
    try:
        return server.start()
    except RuntimeError as exc:
        raise SystemExit(f"{prog}: {exc}") from None
