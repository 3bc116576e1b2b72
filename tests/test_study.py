"""`antleg study` on a real Dask cluster: a scheduler and two workers started here, one killed.

Every point comes back exactly once and equals the serial commands' own figures (`antleg
workspace --json`, `hexapod check --json`, `hexapod sim --json` at the same seed); a resumed
study computes nothing; a point that kills every worker is reported as failed; bad study files
and a dead scheduler end in one line with exit status 2.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import tomlkit
from distributed import Client
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.cli import main
from app.commands._output import tidy
from app.legfile import LegFileError
from app.study.engine import prepare, run
from app.study.file import StudyFileError, parse_study
from app.study.keys import Base
from app.study.plan import make_plan
from app.study.results import read_results

BIN = Path(sys.executable).parent
STROKES = (32.0, 34.0)
SEEDS = (0, 1, 2)
STRIDE_MM = 10.0
CYCLES = 0.5
WS_STEP_MM = 3.0

STUDY = f"""
name = "cluster test"
measure = ["workspace", "force", "check", "sim"]
[vary]
"limits.stroke_deg" = {list(STROKES)}
seed = {list(SEEDS)}
[fixed]
stride_mm = {STRIDE_MM}
[settings]
cycles = {CYCLES}
workspace_step_mm = {WS_STEP_MM}
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _start(argv: list[str], **env: str) -> subprocess.Popen:
    return subprocess.Popen(
        argv,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
        env={**os.environ, **env},
    )


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)


class Cluster:
    """A `dask scheduler` and `dask worker`s, each in its own process group."""

    def __init__(self) -> None:
        self.port = _free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        # One failure allowed: a point that kills its worker twice is given up (the default is 3).
        # A worker holds only the point it runs (no queue: saturation 1), so a worker's death
        # counts against that point alone, not against one waiting behind it.
        self.scheduler = _start(
            [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(self.port),
             "--dashboard-address", ":0"],
            DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES="1",
            DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION="1.0",
        )  # fmt: skip
        self.workers = [self.worker() for _ in range(2)]

    def worker(self) -> subprocess.Popen:
        return _start(
            [str(BIN / "dask"), "worker", self.address, "--nworkers", "1", "--nthreads", "1",
             "--no-dashboard"]
        )  # fmt: skip

    def wait_for(self, n: int) -> None:
        with Client(self.address, timeout=30) as client:
            client.wait_for_workers(n, timeout=60)

    def close(self) -> None:
        for w in self.workers:
            _stop(w)
        _stop(self.scheduler)


@pytest.fixture(scope="module")
def cluster() -> Iterator[Cluster]:
    c = Cluster()
    try:
        c.wait_for(2)
        yield c
    finally:
        c.close()


def _cli(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def _leg_file(folder: Path, stroke: float) -> Path:
    text = Base.default().leg_text
    doc = tomlkit.parse(text)
    doc["limits"]["stroke_deg"] = stroke
    path = folder / f"leg-{stroke:g}.toml"
    path.write_text(tomlkit.dumps(doc))
    return path


def _same(study: float | bool | None, command: object, key: str) -> bool:
    """The study's raw figure, rounded as the command rounds it, is the command's."""
    return tidy({key: study})[key] == command


@pytest.fixture(scope="module")
def finished(cluster: Cluster, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict]:
    """The study run on the cluster, one worker killed once the first batch is written."""
    folder = tmp_path_factory.mktemp("study")
    study = folder / "s.toml"
    study.write_text(STUDY)
    out = folder / "results"
    argv = [str(BIN / "antleg"), "study", str(study), "--scheduler", cluster.address, "--out", str(out)]
    proc = subprocess.Popen(
        [*argv, "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 60
        while not list(out.glob("points-*.parquet")) and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        done_at_kill = sum(pq.read_table(f).num_rows for f in out.glob("points-*.parquet"))
        _stop(cluster.workers[0])  # the worker and its nanny, by their process group
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        _stop(proc)
    cluster.workers[0] = cluster.worker()  # for the tests after this one
    return out, study, {"code": proc.returncode, "out": stdout, "err": stderr, "at_kill": done_at_kill}


def test_every_point_once_after_a_worker_dies(finished):
    out, _, run_info = finished
    assert run_info["code"] == 0, run_info["err"]
    assert 0 < run_info["at_kill"] < len(STROKES) * len(SEEDS)  # the kill came mid-study
    summary = json.loads(run_info["out"])
    assert summary["computed"] == len(STROKES) * len(SEEDS) and summary["failed"] == 0
    rows = read_results(out).to_pylist()
    pairs = sorted((r["limits.stroke_deg"], r["seed"]) for r in rows)
    assert pairs == sorted((s, k) for s in STROKES for k in SEEDS)  # each exactly once
    assert {r["status"] for r in rows} == {"ok"}


def test_points_equal_the_serial_commands(finished, tmp_path):
    out, _, _ = finished
    rows = read_results(out).to_pylist()
    by_point = {(r["limits.stroke_deg"], r["seed"]): r for r in rows}
    workspace: dict[float, dict] = {}
    check: dict[float, dict] = {}
    for (stroke, seed), row in sorted(by_point.items()):
        leg = str(_leg_file(tmp_path, stroke))
        if stroke not in workspace:
            code, text, _ = _cli(["workspace", "--leg", leg, "--step", str(WS_STEP_MM), "--reading", "theta3",
                                  "--json"])  # fmt: skip
            assert code == 0
            workspace[stroke] = json.loads(text)
            code, text, _ = _cli(["hexapod", "check", "--leg", leg, "--gait", "tripod", "--set",
                                  f"stride_mm={STRIDE_MM}", "--json"])  # fmt: skip
            check[stroke] = json.loads(text)["gaits"]["tripod"]
        ws = workspace[stroke]
        assert _same(row["workspace.v_fixed_mm3"], ws["v_fixed_mm3"], "v_fixed_mm3")
        assert _same(row["workspace.v_free_mm3"], ws["v_free_mm3"], "v_free_mm3")
        assert _same(row["workspace.ratio"], ws["ratio"], "ratio")
        c = check[stroke]
        for name in ("min_margin_mm", "speed_mm_s", "worst_torque_ratio", "body_mass_limit_g",
                     "worst_stroke_margin_deg"):  # fmt: skip
            assert _same(row[f"check.{name}"], c[name], name), name
        assert row["check.ok"] == c["ok"] and row["check.carries"] == c["carries"]
        if (stroke, seed) in ((32.0, 1), (34.0, 2)):  # two points against the command (3 walks each)
            code, text, _ = _cli(["hexapod", "sim", "--leg", leg, "--gait", "tripod", "--set",
                                  f"stride_mm={STRIDE_MM}", "--cycles", str(CYCLES), "--seed", str(seed),
                                  "--json"])  # fmt: skip
            assert code == 0
            sim = json.loads(text)["gaits"]["tripod"]
            for name in ("travel_ratio", "travel_mm", "saturated_fraction", "min_static_margin_mm",
                         "loop_gap_mm", "stance_slip_mm", "body_height_min_mm"):  # fmt: skip
                assert _same(row[f"sim.{name}"], sim[name], name), name
            assert row["sim.fell"] == sim["fell"] and row["sim.walks"] == sim["walks"]
    # The seed matters to the physics (each servo rests elsewhere in its dead band) and the rows say so.
    assert len({by_point[(34.0, k)]["sim.travel_mm"] for k in SEEDS}) > 1
    # The foot force at neutral, as the kinematics gives it (the paper leg: 0.5 N by construction).
    assert {round(r["force.neutral_n"], 9) for r in rows} == {0.5}


def test_a_resumed_study_computes_only_what_is_missing(finished, cluster):
    out, study, _ = finished
    code, text, _ = _cli(["study", str(study), "--out", str(out), "--json"])
    assert code == 0
    assert json.loads(text)["computed"] == 0 and json.loads(text)["skipped"] == len(STROKES) * len(SEEDS)
    # One batch lost: exactly its points are computed again, on the cluster.
    batch = sorted(out.glob("points-*.parquet"))[0]
    lost = pq.read_table(batch).num_rows
    batch.unlink()
    code, text, _ = _cli(["study", str(study), "--out", str(out), "--scheduler", cluster.address, "--json"])
    assert code == 0 and json.loads(text)["computed"] == lost
    assert read_results(out).num_rows == len(STROKES) * len(SEEDS)


# A point function the workers do not have installed: built here, in a module no one can
# import, so Dask ships it by value (cloudpickle), as it would a user's own function.
_KILLER = """
def killer(task):
    import os

    from app.study.measure import run_point

    if task.values.get("seed") == 13:  # this point kills its worker, every time
        os._exit(1)
    return run_point(task)
"""


def test_a_killed_client_loses_no_finished_point(cluster, tmp_path):
    study = tmp_path / "s.toml"
    study.write_text(STUDY)
    out = tmp_path / "results"
    argv = [str(BIN / "antleg"), "study", str(study), "--scheduler", cluster.address, "--out", str(out)]
    proc = subprocess.Popen([*argv, "--json"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while not list(out.glob("points-*.parquet")) and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
    finally:
        _stop(proc)  # SIGKILL, mid-study: no chance to tidy up
    kept = read_results(out).num_rows  # every batch on disk is whole
    assert 0 < kept < len(STROKES) * len(SEEDS)
    code, text, err = _cli(["study", str(study), "--scheduler", cluster.address, "--out", str(out), "--json"])
    assert code == 0, err
    assert json.loads(text)["computed"] == len(STROKES) * len(SEEDS) - kept
    assert read_results(out).num_rows == len(STROKES) * len(SEEDS)


def _killer():
    namespace: dict = {"__name__": "antleg_study_test_killer"}
    exec(_KILLER, namespace)
    return namespace["killer"]


def test_a_point_that_kills_every_worker_is_reported_failed(cluster, tmp_path):
    spec = parse_study('measure = ["force"]\n[vary]\nseed = [12, 13, 14]')
    plan = make_plan(spec, Base.default())
    store = prepare(plan, tmp_path / "out")
    with Client(cluster.address, timeout=10) as client:
        report = run(plan, store, client, function=_killer())
    assert report.failed == 1 and report.computed == 2, report.failures
    assert "seed = 13" in report.failures[0] and "KilledWorker" in report.failures[0]
    assert sorted(r["seed"] for r in read_results(tmp_path / "out").to_pylist()) == [12, 14]


def test_a_payload_point_is_the_body_mass_sweep(cluster, tmp_path):
    """`payload` on the cluster: the bracket `hexapod sim --sweep body-mass` finds on that seed."""
    study = tmp_path / "p.toml"
    study.write_text('measure = ["payload"]\n[vary]\nseed = [1]\n[fixed]\ngait = "tripod"\n')
    out = tmp_path / "out"
    code, _, err = _cli(["study", str(study), "--scheduler", cluster.address, "--out", str(out), "--json"])
    assert code == 0, err
    (row,) = read_results(out).to_pylist()
    code, text, _ = _cli(["hexapod", "sim", "--gait", "tripod", "--sweep", "body-mass", "--seed", "1",
                          "--seeds", "1", "--json"])  # fmt: skip
    assert code == 0
    edge = json.loads(text)["gaits"]["tripod"]
    assert edge["walks_at"] is not None and edge["fails_at"] is not None  # a real edge inside 1..400 g
    assert _same(row["payload.walks_at_g"], edge["walks_at"], "walks_at")
    assert _same(row["payload.fails_at_g"], edge["fails_at"], "fails_at")
    assert row["payload.runs"] == edge["runs"] == 2 + 6  # both ends checked, then six halvings
    assert row["payload.walks_at_g"] < row["payload.fails_at_g"]


def test_a_dead_scheduler_is_one_line(tmp_path):
    study = tmp_path / "s.toml"
    study.write_text('measure = ["force"]')
    port = _free_port()  # nothing listens there
    start = time.monotonic()
    code, out, err = _cli(["study", str(study), "--scheduler", f"tcp://127.0.0.1:{port}"])
    assert code == 2 and out == ""
    assert err.startswith("antleg study: error: the scheduler at") and err.count("\n") == 1
    assert time.monotonic() - start < 10.0  # the bound: it answers within 10 s


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ('[vary]\n"geometry.femur" = [1]', "unknown key"),
        ('[vary]\n"geometry.femur_mm" = []', "the list is empty"),
        ('[vary]\n"geometry.femur_mm" = { low = 30, high = 20, steps = 2 }', "the range is empty"),
        ('[vary]\n"geometry.knee_neutral_deg" = [90, 180]', "outside the key's own range"),
        ('[vary]\nstride_mm = { low = 1, high = 200, steps = 3 }', "outside the key's own range"),
        ('[vary]\n"geometry.femur_mm" = { low = 10, high = 30, steps = 40 }\n'
         f"seed = {list(range(26))}", "--max-points 1040"),
        ('[vary]\nscale = [0.5]', "[scaling]"),
        ('[vary]\n"body.mass_g" = { low = 1, high = 2 }', "needs `steps`"),
        ('[sample]\nmethod = "sobol"\nn = 12\n[vary]\n"body.mass_g" = { low = 1, high = 2 }', "power of two"),
        ('[vary]\n"servo.deadband_us" = [10, 300]', "outside the key's own range"),
        ('[vary]\ngait = ["tripod", "gallop"]', "must be one of"),
        ('measure = ["payload"]\n[settings]\nsweep_steps = 0', "`sweep_steps` must be within 1..20"),
        ('measure = ["payload"]\n[vary]\n"body.mass_g" = [10, 20]', "sweeps the body's mass itself"),
    ],
)  # fmt: skip
def test_bad_study_files_are_one_line(tmp_path, text, words):
    study = tmp_path / "s.toml"
    study.write_text(text)
    code, out, err = _cli(["study", str(study), "--out", str(tmp_path / "out")])
    assert code == 2 and out == "" and err.count("\n") == 1, err
    assert err.startswith("antleg study: error: ") and words in err, err
    assert not (tmp_path / "out").exists()  # refused before anything was written


def test_a_point_its_own_file_refuses_is_named_before_any_runs():
    # Every value lies within its key's range, but scaled 20-fold at torque ~ size^6 the servo
    # would give more than the leg file's 100 N·m: the leg file's own check names it.
    spec = parse_study('measure = ["force"]\n[vary]\nscale = [1.0, 20.0]\n'
                       "[scaling]\nmass_exponent = 3\ntorque_exponent = 6")  # fmt: skip
    with pytest.raises(StudyFileError, match=r"the point scale = 20.0: .*torque_nm"):
        make_plan(spec, Base.default())


_keys = st.sampled_from(
    ["geometry.femur_mm", "limits.stroke_deg", "servo.deadband_us", "body.mass_g", "stance.height_mm",
     "stride_mm", "period_s", "torque_scale", "friction", "seed", "gait", "policy", "scale", "mass_g", "nope",
     "mounts.scale", "duty_factor"]
)  # fmt: skip
_numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=32),
    st.integers(-(2**70), 2**70),
    st.text(max_size=4),
)
_ranges = st.fixed_dictionaries(
    {"low": _numbers, "high": _numbers},
    optional={"steps": st.integers(-2, 5), "log": st.booleans(), "extra": st.just(1)},
)
_vary = st.dictionaries(_keys, st.one_of(st.lists(_numbers, max_size=3), _ranges, _numbers), max_size=3)
_files = st.fixed_dictionaries(
    {"vary": _vary},
    optional={
        "measure": st.lists(st.sampled_from(["force", "check", "sim", "workspace", "x"]), max_size=3),
        "sample": st.fixed_dictionaries(
            {"method": st.sampled_from(["grid", "sobol", "lhs", "x"])}, optional={"n": st.integers(-1, 9)}
        ),
        "fixed": st.dictionaries(_keys, _numbers, max_size=2),
        "scaling": st.fixed_dictionaries({"mass_exponent": _numbers, "torque_exponent": _numbers}),
    },
)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_files)
def test_fuzzed_study_files_plan_or_say_why_in_one_line(record):
    try:
        text = tomlkit.dumps(record)
    except (TypeError, ValueError):
        return  # not TOML
    try:
        plan = make_plan(parse_study(text, source="fuzz.toml"), Base.default(), max_points=60)
    except (StudyFileError, LegFileError) as exc:
        message = str(exc)
        assert message.startswith("fuzz.toml") and "\n" not in message and len(message) < 2000
        return
    assert 0 < len(plan.tasks) <= 60 and len({t.key for t in plan.tasks}) == len(plan.tasks)


OPTIMISE = """
name = "optimise test"
measure = ["workspace"]
[vary]
"geometry.femur_mm" = { low = 20, high = 30 }
"limits.stroke_deg" = [30, 34]
[settings]
workspace_step_mm = 3
[optimise]
maximise = "workspace.v_free_mm3"
subject_to = ["workspace.ratio >= 1.3", "workspace.v_free_mm3 <= 30000"]
trials = 6
batch = 3
recheck_seeds = 2
"""


def test_an_optimisation_runs_in_batches_and_rechecks_its_optimum(cluster, tmp_path):
    study = tmp_path / "o.toml"
    study.write_text(OPTIMISE)
    out = tmp_path / "out"
    argv = ["study", str(study), "--scheduler", cluster.address, "--out", str(out), "--json"]
    code, text, err = _cli(argv)
    assert code == 0, err
    record = json.loads(text)
    rows = read_results(out).to_pylist()
    search = [r for r in rows if r["seed"] == 0]
    assert len(rows) == 6 + 2  # six candidates on seed 0, the optimum again at dt/2 on seeds 0 and 1
    assert sorted(r["dt_s"] for r in rows) == [0.00025] * 2 + [0.0005] * 6
    # The optimum is the best candidate that meets both constraints, as its own rows say.
    ok = [r for r in search if r["workspace.ratio"] >= 1.3 and r["workspace.v_free_mm3"] <= 30000]
    best = max(ok, key=lambda r: r["workspace.v_free_mm3"])
    assert record["best"]["objective"] == best["workspace.v_free_mm3"]
    assert record["best"]["values"]["geometry.femur_mm"] == round(best["geometry.femur_mm"], 4)
    assert record["recheck"]["dt_s"] == 0.00025 and record["recheck"]["seeds"] == 2
    # Run again: Optuna, told the same figures, asks the same candidates; nothing is computed.
    before = sorted(p.name for p in out.glob("points-*.parquet"))
    code, again, _ = _cli(argv)
    assert code == 0 and json.loads(again)["best"] == record["best"]
    assert sorted(p.name for p in out.glob("points-*.parquet")) == before
