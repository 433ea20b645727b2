"""Shared helpers of the benchmark scripts: default paths, CPU pinning, the MuJoCo peer, machine info."""

from __future__ import annotations

import contextlib
import datetime
import importlib.util
import io
import os
import platform
import tempfile
import time
from pathlib import Path
from types import ModuleType

REPO_ROOT = Path(__file__).resolve().parents[1]

#: The five Protocol #1 sequences (one per object), in the order of the paper's tables.
SEQUENCES = (
    "ycb-006_mustard_bottle-20200709-subject-01-20200709_143211",
    "ycb-005_tomato_soup_can-20200709-subject-01-20200709_142853",
    "ycb-004_sugar_box-20200918-subject-06-20200918_113441",
    "ycb-052_extra_large_clamp-20200709-subject-01-20200709_152843",
    "ycb-025_mug-20200709-subject-01-20200709_150949",
)

#: Upstream physics: 2.5 ms timestep, 10 substeps = one 25 ms control step.
CONTROL_DT = 0.025
#: The alternative (cheaper) setting: 5 ms x 5 substeps, the same 25 ms control step.
ALT_SIM = {"timestep": 0.005, "substeps": 5}


def default_data_dir() -> str:
    """``$VIVIDEX_DATA``, else ``../shared/vividex-data`` next to the repository root."""
    return os.environ.get("VIVIDEX_DATA") or str(REPO_ROOT.parent / "shared" / "vividex-data")


def default_peer_path() -> str:
    """``$VIVIDEX_MUJOCO_PEER``, else ``../shared/tools/mujoco_peer.py`` next to the repository root."""
    return os.environ.get("VIVIDEX_MUJOCO_PEER") or str(REPO_ROOT.parent / "shared" / "tools" / "mujoco_peer.py")


def trajectory_path(data_dir: str, sequence: str) -> str:
    return os.path.join(data_dir, "trajectories", "ycb", sequence + ".npz")


def short_name(sequence: str) -> str:
    """``ycb-006_mustard_bottle-2020...`` -> ``006_mustard_bottle``."""
    return sequence.split("-")[1]


def pin_current_thread(cpu: int) -> str:
    """Pin the calling thread (and the threads it spawns later) to one CPU; ``cpu < 0``: leave as is."""
    if cpu < 0 or not hasattr(os, "sched_setaffinity"):
        return "not pinned"
    os.sched_setaffinity(0, {cpu})
    return f"pinned to CPU {cpu}"


def unpin_current_thread() -> None:
    """Let the calling thread (and threads spawned from now on) run on every CPU again."""
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, range(os.cpu_count() or 1))


class MujocoPeer:
    """In-process use of ``mujoco_peer.py``: compose the upstream scene, replay a reference open loop.

    ``replay_ms(sequence)`` returns the peer's own timing (mean wall time of one 25 ms control step,
    only ``ctrl`` + gravity compensation + 10 x ``mj_step`` inside the timer) and keeps the peer's
    physics summary line (max lift, contacts, final error) in ``last_summary``.
    """

    def __init__(self, peer_path: str, data_dir: str) -> None:
        spec = importlib.util.spec_from_file_location("mujoco_peer", peer_path)
        if spec is None or spec.loader is None:
            raise FileNotFoundError(f"MuJoCo peer not found: {peer_path}")
        self.module: ModuleType = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(self.module)
        self.module.DATA = os.path.abspath(data_dir)  # the peer reads its data dir from this global
        self._xml: dict[str, str] = {}
        self.last_summary = ""

    def scene_path(self, sequence: str) -> str:
        if sequence not in self._xml:
            with tempfile.NamedTemporaryFile("w", suffix=".xml", delete=False) as f:
                f.write(self.module.scene_for(sequence))
            self._xml[sequence] = f.name
        return self._xml[sequence]

    def replay_ms(self, sequence: str, repeats: int = 1) -> float:
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            ms = self.module.replay(self.scene_path(sequence), sequence, repeats)
        self.last_summary = out.getvalue().strip().splitlines()[-1] if out.getvalue().strip() else ""
        return float(ms)

    def close(self) -> None:
        for path in self._xml.values():
            with contextlib.suppress(OSError):
                os.unlink(path)
        self._xml.clear()


class BackgroundLoad:
    """CPU time used by *other* processes while a measurement runs, in cores (0 = quiet machine).

    Machine busy time from ``/proc/stat`` minus this process's own CPU time, over the wall time
    between ``start()`` and ``stop()``. On a shared VM this tells which numbers were disturbed.
    """

    def __init__(self) -> None:
        self._t0 = self._busy0 = self._own0 = 0.0

    @staticmethod
    def _machine_busy_s() -> float:
        try:
            with open("/proc/stat") as f:
                fields = [float(x) for x in f.readline().split()[1:]]
        except OSError:
            return float("nan")
        idle = fields[3] + (fields[4] if len(fields) > 4 else 0.0)  # idle + iowait
        busy = sum(fields[:8]) - idle  # user nice system idle iowait irq softirq steal
        return busy / os.sysconf("SC_CLK_TCK")

    @staticmethod
    def _own_s() -> float:
        t = os.times()
        return t.user + t.system

    def start(self) -> "BackgroundLoad":
        self._t0, self._busy0, self._own0 = time.perf_counter(), self._machine_busy_s(), self._own_s()
        return self

    def stop(self) -> float:
        wall = time.perf_counter() - self._t0
        other = (self._machine_busy_s() - self._busy0) - (self._own_s() - self._own0)
        return max(other, 0.0) / wall if wall > 0 else float("nan")


def quiet_import_gymnasium_robotics() -> None:
    """Import gymnasium-robotics once with its import-time notice (on stderr) silenced."""
    import warnings

    with contextlib.redirect_stderr(io.StringIO()), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with contextlib.suppress(ImportError):
            import gymnasium_robotics  # noqa: F401


def machine_info() -> str:
    """One line: date, CPU model, core count, load average, Python / MuJoCo / vividex versions."""
    model = platform.processor() or platform.machine()
    with contextlib.suppress(OSError):
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    try:
        import mujoco

        mj = mujoco.__version__
    except ImportError:
        mj = "n/a"
    from vividex_envs import _vividex

    load = "load average %.2f %.2f %.2f" % os.getloadavg() if hasattr(os, "getloadavg") else "load n/a"
    return (f"{datetime.date.today().isoformat()}, {model}, {os.cpu_count()} CPUs ({load}), "
            f"Python {platform.python_version()}, mujoco {mj}, "
            f"vividex_envs {_vividex.__version__} ({_vividex.build_profile} build)")
