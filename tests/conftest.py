"""Shared problem factories: robots and systems with known dimensions (n, r, l).

* ``arm``: the paper's two-link arm (n = 2), robots/two_link_arm.urdf.
* ``arm_full_system``: tip on the line z = -L (r = 1), output x, both joints active (l = 2).
* ``arm_under_system``: the same with joint2 passive (l = 1).
* ``ur5``, ``solo12``: example-robot-data models (n = 6 fixed; n = 18 free-flyer).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import flatforce as ff

ROOT = Path(__file__).resolve().parents[1]


def pytest_configure(config):
    """On a cold kernel cache (the first run on a machine, or kernel sources no run has compiled
    yet), compile the suite's kernels first, in two processes (tests/warm_kernels.py), before the
    workers start: else every worker compiles the kernels its first tests meet, the same ones at
    the same time.  Off with FLATFORCE_NO_WARMUP=1; a worker (pytest-xdist) never starts it."""
    if hasattr(config, "workerinput") or os.environ.get("FLATFORCE_NO_WARMUP") or not warm_up_needed():
        return
    script = Path(__file__).with_name("warm_kernels.py")
    procs = [subprocess.Popen([sys.executable, str(script), part], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL) for part in ("A", "B")]  # fmt: skip
    for p in procs:
        try:
            p.wait(timeout=600)
        except subprocess.TimeoutExpired:  # the tests compile what is missing themselves
            p.kill()


#: the kernels tests/warm_kernels.py compiles at its top level (module.function): one missing from
#: the cache (a cold one, or one a single `flatforce run` filled: the kernels are cached by content,
#: shared by every checkout of the same sources) and the warm-up runs, loading the others
WARM_KERNELS = ("mujoco.sample_at", "friction.control_split_plant_ext", "friction.control_split_ext",
                "friction.plant_slipping", "friction.plant_stuck_joints", "lu.lu_solve", "step.plant_kkt",
                "step.plant_kkt_basic", "step.eval_packed", "step.eval_packed_basic", "step.control_chart",
                "step.control_chart_basic", "step.control_split_plant", "newton.newton_point",
                "newton.newton_point_basic", "signals.eval_rows", "rk4.block_rate")  # fmt: skip


def tagged_processes(tag: str) -> list[int]:
    """The live processes whose environment carries ``tag`` (inherited from the run that set
    it: the run's own children and theirs)."""
    found = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if tag.encode() in (d / "environ").read_bytes():
                    found.append(int(d.name))
            except OSError:  # gone meanwhile, or not ours to read
                pass
    return found


def warm_up_needed() -> bool:
    """True when a kernel of :data:`WARM_KERNELS` has no cached index."""
    from flatforce.kernels import cache_is_cold

    return cache_is_cold(WARM_KERNELS)


def pytest_collection_modifyitems(config, items):
    """The slow tests (the notebooks, the browser) first, each in its own order: pytest-xdist
    hands tests out in collection order (after the ``xdist_group``s, largest first), so a long
    test collected last would leave the other worker idle at the end of the run."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)  # (a stable sort)


ARM_URDF = ROOT / "robots" / "two_link_arm.urdf"
L_LINE = 1.2  # depth of the paper's dashed line below the base [m]


def arm_systems(robot, L=L_LINE):
    line = ff.FramePosition("tip", axes=[[0, 0, -1]], target=L, name="line")
    x = ff.FramePosition("tip", axes=[[1, 0, 0]], name="x")
    full = ff.ConstrainedSystem(robot, [line], [x])
    under = ff.ConstrainedSystem(robot, [line], [x], actuated=["joint1"])
    return full, under


@pytest.fixture(scope="session")
def arm():
    return ff.Robot.from_urdf(ARM_URDF)


@pytest.fixture(scope="session")
def arm_full_system(arm):
    return arm_systems(arm)[0]


@pytest.fixture(scope="session")
def arm_under_system(arm):
    return arm_systems(arm)[1]


@pytest.fixture(scope="session")
def ur5():
    return ff.Robot.from_example_robot_data("ur5")


@pytest.fixture(scope="session")
def solo12():
    return ff.Robot.from_example_robot_data("solo12")


SOLO_FEET = ["FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT"]


def solo_standing_system(robot, q):
    """solo12 on four point feet at their positions in q: n = 18, r = 12, l = 12."""
    import pinocchio as pin

    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    feet = [
        ff.FramePosition(f, target=data.oMf[robot.frame_id(f)].translation.copy(), name=f)
        for f in SOLO_FEET
    ]
    base = ff.FramePlacement("base_link", name="base")
    return ff.ConstrainedSystem(robot, feet, [base])
