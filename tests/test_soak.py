"""Soak: 100 consecutive executions in one process, on one world and planning scene.

As `grounded evaluate` runs scenes (executor.experiments.evaluation reuses one World and one
PlanningScene per process): a new context and seeded layout of T1 per execution, the goal
a ground-truth fixture. Nothing may crash, and the resident memory may grow by less than
10 % from the 10th execution to the 100th (the first ones fill caches: renderer, checker
shapes, solvers). Slow (about 15-30 s per execution): `make soak`, never in CI.
"""

import collections
import time

import numpy as np
import pytest

pytestmark = pytest.mark.slow

EXECUTIONS = 100
# Resident memory is compared from this execution (1-based) to the last.
BASELINE = 10
MAX_GROWTH = 0.10
TASK = "T1"


def resident_kib() -> int:
    """This process's resident set size (kiB), from /proc/self/status."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError("no VmRSS line in /proc/self/status")


def test_hundred_executions_in_one_process_keep_memory_steady(capsys, record_property):
    pytest.importorskip("pydrake")
    from executor.experiments.evaluation import DEFAULT_TIME_STEP
    from executor.execution.params import ExecutionParams
    from executor.execution.pipeline import execute_task
    from executor.world.layout import sample_layout
    from executor.motion.scene import PlanningScene
    from executor.world.scenario import load_scenario
    from executor.world.diagram import build_world
    from tests.executor.goal_fixtures import ground_truth_goal_fixture

    scenario = load_scenario()
    world = build_world(scenario, time_step=DEFAULT_TIME_STEP)
    params = ExecutionParams()
    scene = PlanningScene(scenario, params=params.motion, seed=0)
    goal = ground_truth_goal_fixture(world, TASK, seed=1)
    rss, stages = [], collections.Counter()
    start = time.perf_counter()
    for k in range(EXECUTIONS):
        context = world.create_context()
        world.apply_layout(context, sample_layout(scenario, np.random.default_rng(k), task=TASK))
        report = execute_task(world, context, goal, TASK, seed=k, params=params, scene=scene)
        stages.update(o.stage for o in report.objects)
        rss.append(resident_kib())
        if (k + 1) % 10 == 0:
            with capsys.disabled():
                print(f"\nsoak: {k + 1} executions, {time.perf_counter() - start:.0f} s, RSS {rss[-1] / 1024:.0f} MiB",
                      flush=True)
    wall = time.perf_counter() - start

    base, last = rss[BASELINE - 1], rss[-1]
    growth = last / base - 1.0
    summary = (
        f"soak: {EXECUTIONS} executions of {TASK} in {wall:.0f} s ({wall / EXECUTIONS:.1f} s each); "
        f"RSS {rss[0] / 1024:.0f} MiB after 1, {base / 1024:.0f} MiB after {BASELINE}, "
        f"{last / 1024:.0f} MiB after {EXECUTIONS} ({growth:+.1%}); max {max(rss) / 1024:.0f} MiB; "
        f"object stages {dict(stages)}"
    )
    with capsys.disabled():
        print(f"\n{summary}\nsoak: RSS (MiB) after each execution: {[round(r / 1024) for r in rss]}")
    record_property("rss_kib", rss)
    record_property("wall_s", round(wall, 1))
    assert growth < MAX_GROWTH, summary
