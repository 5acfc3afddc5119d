"""The first run: what compiles, where it is cached, what the user is told, and the warm-up
process that compiles the simulation's kernels on the second core (flatforce.app.warm)."""

from __future__ import annotations

import os
import subprocess
import sys
import re
from pathlib import Path

import numpy as np

import flatforce as ff
from flatforce import kernels
from flatforce.app.cli import main
from flatforce.app.job import Job
from flatforce.kernels import newton, step

ROOT = Path(__file__).resolve().parents[1]


def test_console_script_points_at_the_cli():
    line = re.search(r'^flatforce = "([\w.]+):(\w+)"$', (ROOT / "pyproject.toml").read_text(), re.M)
    module, func = line.groups()
    import importlib

    assert getattr(importlib.import_module(module), func) is main


def test_a_config_without_orientation_rows_uses_the_basic_kernels():
    """paper_full has position rows only: its evaluator's kernels are the *_basic variants, which
    never reach the orientation code; talos (sole placements) takes the full ones.  Both give the
    same rows (the compiled-vs-NumPy tests check each against the oracle).  Most robot configs
    (ur5_table, solo12_stand, talos_stand) have orientation rows; the paper's arm and the five-bar
    have none."""
    arm = Job.from_file(ROOT / "configs/paper_full.yaml")
    ks = arm.controller.evaluator.kernels
    assert not ks.orientation and ks.control_chart is step.control_chart_basic
    assert ks.eval_packed is step.eval_packed_basic and ks.newton_point is newton.newton_point_basic
    robot = ff.Robot.from_urdf(ROOT / "robots/two_link_arm.urdf")
    sysm = ff.ConstrainedSystem(robot, [ff.FrameOrientation("tip", axes=[[0, 0, 1]], name="yaw")],
                                [ff.JointCoordinate("joint1")], actuated=["joint1", "joint2"])  # fmt: skip
    assert sysm.evaluator.kernels.orientation and sysm.evaluator.kernels.eval_packed is step.eval_packed


def test_basic_and_full_kernels_agree_on_rows_without_orientation():
    job = Job.from_file(ROOT / "configs/five_bar.yaml")  # a loop closure and a point
    ev = job.controller.evaluator
    assert not ev.kernels.orientation
    rng = np.random.default_rng(3)
    q, v = job.q0 + 0.05 * rng.standard_normal(job.q0.size), rng.standard_normal(job.v0.size)
    ev.pinocchio_pass(q, v)
    step.eval_packed_basic(q, v, ev.Jw, ev.X, ev.I, ev.F)
    basic = (ev.value.copy(), ev.J.copy(), ev.drift.copy())
    step.eval_packed(q, v, ev.Jw, ev.X, ev.I, ev.F)
    for a, b in zip(basic, (ev.value, ev.J, ev.drift)):
        assert np.array_equal(a, b)


def test_the_warm_up_and_the_prime_compile_the_signatures_the_run_uses():
    """The warm-up compiles the LU kernels and the fused step for the types every config calls
    them with (it reads no config); the run's prime calls the RK4 stages and the chart solve on
    its job.  Runs afterwards, of the paper's arm, a free-flyer and a phased task, add no new
    signature to any of them (they load what the two compiled), and a primed job's results are
    the unprimed job's, array for array (the prime works on scratch copies)."""
    from flatforce.app.warm import main as warm_main
    from flatforce.app.warm import prime, warm
    from flatforce.kernels import lu, rk4

    assert warm() == ["lu", "control_split_plant"] and warm_main([]) == 0
    overrides = ["simulation.duration=0.05"]
    job = Job.from_file(ROOT / "configs/paper_full.yaml", overrides)
    assert prime(job, plot=True) == ["rk4", "control_chart", "matplotlib"]
    ks = (lu.lu_solve, lu.lu_resolve, lu.det_sign, step.control_split_plant, rk4.stage, rk4.combine,
          step.control_chart_basic)  # fmt: skip
    before = {k.__name__: len(k.signatures) for k in ks}
    assert all(before.values()), before
    primed = job.simulate()
    assert primed.completed
    assert {k.__name__: len(k.signatures) for k in ks} == before
    plain = Job.from_file(ROOT / "configs/paper_full.yaml", overrides).simulate()
    for name in ("q", "v", "tau", "lam", "e"):
        assert np.array_equal(getattr(primed, name), getattr(plain, name)), name
    fused = len(step.control_split_plant.signatures)
    for config in ("solo12_stand.yaml", "ur5_touch_slide_lift.yaml"):
        other = Job.from_file(ROOT / "configs" / config, ["simulation.duration=0.01"])
        assert other.simulate().completed
    assert len(step.control_split_plant.signatures) == fused


def test_the_prime_of_a_phased_task_leaves_its_chart_solves_to_the_run():
    from flatforce.app.warm import prime

    phased = Job.from_file(ROOT / "configs/ur5_touch_slide_lift.yaml")
    assert prime(phased) == ["rk4"]  # several laws: the run compiles their chart solves as it goes


def test_the_run_waits_for_the_warm_up_at_most_its_timeout():
    from flatforce.app.warm import finish

    finish(None)  # no warm-up started
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    finish(proc, timeout=0.2)
    assert proc.wait(5) != 0  # killed, not waited for


def test_first_run_says_why_it_is_slow(tmp_path, monkeypatch, capsys):
    """A cold cache: one line says the kernels compile; an in-process call starts no second
    process (only the shell command does)."""
    from flatforce.app import warm

    monkeypatch.setattr(kernels, "cache_is_cold", lambda: True)
    started = []
    monkeypatch.setattr(warm, "start", lambda *a: started.append(a))
    code = main(["run", str(ROOT / "configs/paper_full.yaml"), "-o", str(tmp_path), "--no-plot", "-q",
                 "--set", "simulation.duration=0.05"])  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0 and out.splitlines()[0] == "compiling kernels (first run only) ..." and started == []
    monkeypatch.setattr(kernels, "cache_is_cold", lambda: False)
    main(["run", str(ROOT / "configs/paper_full.yaml"), "-o", str(tmp_path), "--no-plot", "-q",
          "--set", "simulation.duration=0.05"])  # fmt: skip
    assert "compiling kernels" not in capsys.readouterr().out


def test_the_cache_stamp_follows_numba_to_its_cache_dir(tmp_path):
    """With the cache elsewhere than beside the sources (NUMBA_CACHE_DIR; numba's user-wide
    cache when the package folder is read-only), the stamp of the kernel sources lives there
    too, and a stale cached kernel there is removed."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    code = ("import flatforce.kernels as k; d = k.cache_dir(); print(d); "
            "print((d / 'kernels.sha256').read_text() == k._digest())")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout.split()
    cache = Path(out[0])
    assert cache.is_relative_to(tmp_path) and out[1] == "True"
    (cache / "kernels.sha256").write_text("a stamp of other sources")
    stale = cache / "step.control_chart-1.py311.nbi"
    stale.write_text("stale")
    subprocess.run([sys.executable, "-c", "import flatforce.kernels"], env=env, check=True)
    assert not stale.exists() and (cache / "kernels.sha256").read_text() != "a stamp of other sources"


def test_import_flatforce_loads_no_submodule():
    """``import flatforce`` is light (the command line and the warm-up start at once); a public
    name loads its module on first use, and an unknown one is an AttributeError naming it."""
    code = ("import sys, flatforce as ff; print(sorted(m for m in sys.modules if m.startswith('flatforce.')), "
            "'numba' in sys.modules, 'pinocchio' in sys.modules); ff.FlatController; "
            "print('flatforce.law.controller' in sys.modules, 'FlatController' in dir(ff))")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split("\n")
    assert out[0] == "[] False False" and out[1] == "True True"
    import pytest

    with pytest.raises(AttributeError, match="no attribute 'FlatControler'"):
        ff.FlatControler  # noqa: B018
    assert set(ff.__all__) <= set(dir(ff))


def _cache_of(pythonpath, env, code="import flatforce.kernels as k; print(k.cache_dir())"):
    """What ``code`` prints, run with the package of ``pythonpath`` (from a folder of its own:
    ``python -c`` puts the working folder first on the path)."""
    env = {**env, "PYTHONPATH": str(pythonpath)}
    code = f"import flatforce; assert flatforce.__file__.startswith({str(pythonpath)!r}), flatforce.__file__; {code}"
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True,
                          cwd=Path(env["NUMBA_CACHE_DIR"]).parent).stdout.split()  # fmt: skip


def test_a_second_checkout_of_the_same_sources_loads_the_kernels_the_first_compiled(tmp_path):
    """The cache is keyed by content, not by checkout: a copy of the package elsewhere (a fresh
    clone, a reinstall) finds the folder the first one filled and loads its kernels (numba's
    cache hits, no miss); a kernel source that differs by one comment has a folder of its own."""
    import shutil

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    copy = tmp_path / "copy"
    shutil.copytree(ROOT / "flatforce", copy / "flatforce", ignore=shutil.ignore_patterns("__pycache__"))
    call = ("import numpy as np, flatforce.kernels as k; from flatforce.kernels.checks import output_checks as f; "
            "z = np.zeros(0); f(z, z, np.full(1, np.nan), np.zeros(0, np.int64), z, 0.0, z, z); "
            "print(k.cache_dir(), sum(f.stats.cache_hits.values()), sum(f.stats.cache_misses.values()))")  # fmt: skip
    first = _cache_of(ROOT, env, call)
    second = _cache_of(copy, env, call)
    assert Path(first[0]).is_relative_to(tmp_path / "cache" / "flatforce") and Path(first[0]).name.startswith("kernels-")
    assert first[2] == "1" and second[0] == first[0] and second[1:] == ["1", "0"], (first, second)  # compiled once, loaded
    with open(copy / "flatforce" / "kernels" / "checks.py", "a") as f:
        f.write("# another source\n")
    assert _cache_of(copy, env)[0] != first[0]


def test_the_cache_keeps_the_folders_used_last(tmp_path):
    """A new content key prunes the folders beside it to the six used last (by their stamps)."""
    root = tmp_path / "cache" / "flatforce"
    for i in range(8):
        d = root / f"kernels-old{i}"
        d.mkdir(parents=True)
        (d / "kernels.sha256").write_text("old")
        os.utime(d / "kernels.sha256", (1e9 + i, 1e9 + i))
    current = Path(_cache_of(ROOT, {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")})[0])
    left = sorted(d.name for d in root.glob("kernels-*"))
    assert current.name in left and len(left) == 6
    assert sorted(set(left) - {current.name}) == [f"kernels-old{i}" for i in range(3, 8)]  # the newest five


def test_an_unwritable_cache_folder_leaves_the_kernels_to_numbas_own_locators(tmp_path):
    """Where ``~/.cache/flatforce`` cannot be made (here $XDG_CACHE_HOME is a file), the kernels
    are cached where numba puts them (``__pycache__`` beside the sources) and still run."""
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"} | {"XDG_CACHE_HOME": str(blocker)}
    code = ("import numpy as np, flatforce.kernels as k; from flatforce.kernels.checks import output_checks as f; "
            "z = np.zeros(0); print(k.cache_dir(), f(z, z, np.full(1, np.nan), np.zeros(0, np.int64), z, 0.0, z, z))")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout.split()
    assert not Path(out[0]).is_relative_to(tmp_path) and "kernels-" not in out[0] and out[1] == "0"


def test_the_suites_warm_up_list_names_kernels():
    """tests/conftest.py decides whether to warm the cache by these kernels' cached indexes: each
    is a compiled kernel of flatforce.kernels, cached (numba ``cache=True``)."""
    import importlib

    from conftest import WARM_KERNELS

    for name in WARM_KERNELS:
        module, func = name.split(".")
        kernel = getattr(importlib.import_module(f"flatforce.kernels.{module}"), func)
        assert kernel._cache is not None and type(kernel._cache).__name__ == "FunctionCache", name
