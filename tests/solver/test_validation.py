"""Malformed job documents: each must be refused with an error naming the field, both by
``app.solver.problem.build.job_errors`` and by ``dlcc solve FILE`` (exit code 2, one line per error of
the form ``error: <field>: <reason>`` on stderr, no traceback). No NLP is ever solved here: every
document is invalid, so the CLI stops before the pipeline."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from app.solver.problem.build import job_errors

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
BASE_TEXT = (EXAMPLES / "seed-expression.json").read_text()
LINE = re.compile(r"^error: (\S+): (\S.*)$")


def base() -> dict:
    return json.loads(BASE_TEXT)


def mutated(fn: Callable[[dict], None]) -> str:
    doc = base()
    fn(doc)
    return json.dumps(doc)


def patched_text(old: str, new: str) -> str:
    """Edit the JSON text itself (for NaN / Infinity, which json.dumps would not write by default)."""
    assert old in BASE_TEXT
    return BASE_TEXT.replace(old, new, 1)


def p2p(start, goal):
    def fn(d):
        d["trajectory"] = {"type": "point-to-point", "start": start, "goal": goal, "duration": 1.0}
        del d["final_state"]

    return fn


def set_(path: str, value):
    """d[a][b][0] = value, for path 'a.b.0'."""

    def fn(d):
        *parents, last = path.split(".")
        node = d
        for p in parents:
            node = node[int(p)] if isinstance(node, list) else node[p]
        if isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value

    return fn


def three_links(d):
    d["robot"]["links"].append(dict(d["robot"]["links"][0]))
    d["actuators"].append(dict(d["actuators"][0]))


def three_link_p2p(d):
    three_links(d)
    p2p([1.1, 0.0], [0.0, 1.6])(d)


# (id, JSON text of the document, expected field, word expected in the reason or None)
CASES: list[tuple[str, str, str, str | None]] = [
    ("negative-mass", mutated(set_("robot.links.1.mass", -2.0)), "robot.links.1.mass", None),
    ("negative-inertia", mutated(set_("robot.links.0.inertia", -0.1)), "robot.links.0.inertia", None),
    ("zero-length", mutated(set_("robot.links.0.length", 0.0)), "robot.links.0.length", None),
    ("com-beyond-length", mutated(set_("robot.links.0.com", 1.5)), "robot.links.0.com", "length"),
    ("zero-links", mutated(set_("robot.links", [])), "robot.links", None),
    ("negative-gravity", mutated(set_("robot.gravity", -9.81)), "robot.gravity", None),
    ("too-few-actuators", mutated(lambda d: d["actuators"].pop()), "actuators", "joints"),
    (
        "too-many-actuators",
        mutated(lambda d: d["actuators"].append(d["actuators"][0])),
        "actuators",
        "joints",
    ),
    ("no-actuators", mutated(set_("actuators", [])), "actuators", None),
    ("zero-stall-torque", mutated(set_("actuators.0.stall_torque", 0.0)), "actuators.0.stall_torque", None),
    ("negative-gear-ratio", mutated(set_("actuators.1.gear_ratio", -3.0)), "actuators.1.gear_ratio", None),
    (
        "trajectory-joints-3",
        mutated(lambda d: d["trajectory"]["joints"].append("t")),
        "trajectory.joints",
        "joints",
    ),
    (
        "trajectory-joints-1",
        mutated(lambda d: d["trajectory"]["joints"].pop()),
        "trajectory.joints",
        "joints",
    ),
    ("nan-tolerance", patched_text('"tolerance": 0.1', '"tolerance": NaN'), "tolerance", "finite"),
    ("infinite-gravity", patched_text('"gravity": 9.81', '"gravity": Infinity'), "robot.gravity", "finite"),
    (
        "infinite-stall-torque",
        patched_text('"stall_torque": 50.0', '"stall_torque": -Infinity'),
        "actuators.0.stall_torque",
        None,
    ),
    ("nan-mass", patched_text('"mass": 2.0', '"mass": NaN'), "robot.links.0.mass", "finite"),
    (
        "nan-parameter",
        patched_text('"duration": 1.0}', '"duration": 1.0, "parameters": {"a": NaN}}'),
        "trajectory.parameters.a",
        "finite",
    ),
    ("unknown-robot-type", mutated(set_("robot.type", "sdf")), "robot", "sdf"),
    ("unknown-preset", mutated(set_("robot", {"type": "preset", "name": "seed-9r"})), "robot.name", None),
    ("unknown-trajectory-type", mutated(set_("trajectory.type", "spline")), "trajectory", "spline"),
    ("missing-trajectory", mutated(lambda d: d.pop("trajectory")), "trajectory", None),
    (
        "unsafe-expression",
        mutated(set_("trajectory.joints.1", "__import__('os').system('x')")),
        "trajectory.joints.1",
        "not allowed",
    ),
    ("attribute-expression", mutated(set_("trajectory.joints.0", "t.real")), "trajectory.joints.0", None),
    ("unknown-name", mutated(set_("trajectory.joints.0", "omega*t")), "trajectory.joints.0", "omega"),
    ("caret-power", mutated(set_("trajectory.joints.0", "t^2")), "trajectory.joints.0", "**"),
    ("blank-expression", mutated(set_("trajectory.joints.0", "   ")), "trajectory.joints.0", "empty"),
    ("non-string-expression", mutated(set_("trajectory.joints.0", 3)), "trajectory.joints.0", None),
    ("non-finite-path", mutated(set_("trajectory.joints.0", "log(t)")), "trajectory.joints.0", "finite"),
    (
        "reserved-parameter",
        mutated(set_("trajectory.parameters", {"sin": 1.0})),
        "trajectory.joints.0",
        "sin",
    ),
    ("zero-duration", mutated(set_("trajectory.duration", 0.0)), "trajectory.duration", None),
    ("unreachable-goal", mutated(p2p([1.1, 0.0], [2.5, 0.0])), "trajectory.goal", "reach"),
    ("unreachable-start", mutated(p2p([0.0, -3.0], [0.0, 1.6])), "trajectory.start", "reach"),
    ("p2p-on-3-link-arm", mutated(three_link_p2p), "trajectory.start", "2-link"),
    (
        "p2p-final-state-free",
        mutated(lambda d: (p2p([1.1, 0.0], [0.0, 1.6])(d), d.__setitem__("final_state", "free"))),
        "final_state",
        None,
    ),
    (
        "waypoints-times-not-increasing",
        mutated(
            set_(
                "trajectory",
                {"type": "waypoints", "times": [0, 0.6, 0.6], "points": [[0, 0], [1, 1], [2, 2]]},
            )
        ),
        "trajectory.times",
        "increasing",
    ),
    (
        "waypoints-times-not-from-zero",
        mutated(set_("trajectory", {"type": "waypoints", "times": [0.5, 1], "points": [[0, 0], [1, 1]]})),
        "trajectory.times",
        "start at 0",
    ),
    (
        "waypoints-wrong-width",
        mutated(set_("trajectory", {"type": "waypoints", "times": [0, 1], "points": [[0, 0, 0], [1, 1, 1]]})),
        "trajectory.points.0",
        "joints",
    ),
    (
        "waypoints-tool-unreachable",
        mutated(
            set_(
                "trajectory",
                {"type": "waypoints", "space": "tool", "times": [0, 1], "points": [[1, 0], [2.4, 0]]},
            )
        ),
        "trajectory.points.1",
        "reach",
    ),
    ("tolerance-zero", mutated(set_("tolerance", 0.0)), "tolerance", None),
    ("tolerance-negative", mutated(set_("tolerance", -0.1)), "tolerance", None),
    ("elements-too-few", mutated(set_("discretization.elements", 1)), "discretization.elements", None),
    ("elements-too-many", mutated(set_("discretization.elements", 100000)), "discretization.elements", None),
    ("elements-fractional", mutated(set_("discretization.elements", 40.5)), "discretization.elements", None),
    ("degree-zero", mutated(set_("discretization.degree", 0)), "discretization.degree", None),
    ("degree-too-high", mutated(set_("discretization.degree", 12)), "discretization.degree", None),
    ("unknown-scheme", mutated(set_("discretization.scheme", "gauss")), "discretization.scheme", "radau"),
    ("fixed-payload-without-mass", mutated(set_("payload", {"mode": "fixed"})), "payload.mass", None),
    (
        "fixed-payload-negative",
        mutated(set_("payload", {"mode": "fixed", "mass": -1.0})),
        "payload.mass",
        None,
    ),
    ("unknown-payload-mode", mutated(set_("payload", {"mode": "sometimes"})), "payload", "sometimes"),
    ("unknown-top-level-field", mutated(set_("colour", "red")), "colour", None),
    ("unknown-nested-field", mutated(set_("robot.links.0.colour", "red")), "robot.links.0.colour", None),
    ("weights-Q-wrong-length", mutated(set_("weights.Q", [1.0, 2.0, 3.0])), "weights.Q", "4"),
    ("weights-R-wrong-length", mutated(set_("weights.R", [1.0, 2.0, 3.0])), "weights.R", "2"),
    ("final-state-invalid", mutated(set_("final_state", "maybe")), "final_state", None),
    ("unknown-controller", mutated(set_("controller", {"type": "pid"})), "controller", "pid"),
    (
        "joint-limits-exclude-start",
        mutated(set_("robot.joint_limits", [{"position": [0.5, 1.0]}, {}])),
        "robot.joint_limits.0.position",
        None,
    ),
    (
        "joint-limits-unordered",
        mutated(set_("robot.joint_limits", [{"position": [1.0, 0.0]}, {}])),
        "robot.joint_limits.0.position",
        None,
    ),
    ("document-not-an-object", json.dumps([1, 2, 3]), "(document)", None),
]
IDS = [c[0] for c in CASES]
assert len(set(IDS)) == len(IDS)


def dlcc_command() -> list[str]:
    script = Path(sys.executable).with_name("dlcc")
    if script.exists():
        return [str(script)]
    return [sys.executable, "-c", "from app.cli import main; main()"]


def cli_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("COLUMNS", "LINES")}
    env["PYTHONPATH"] = str(ROOT)
    return env


def run_cli(path: Path | str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*dlcc_command(), "solve", str(path)],
        cwd=cwd,
        env=cli_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )


def assert_error_lines(proc: subprocess.CompletedProcess, expected: list[tuple[str, str]] | None = None):
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and "Traceback" not in proc.stdout
    assert proc.stdout == ""
    lines = proc.stderr.splitlines()
    assert lines, "no error printed"
    for line in lines:
        assert LINE.match(line), f"not of the form 'error: <field>: <reason>': {line!r}"
    if expected is not None:
        assert lines == [f"error: {f}: {r}" for f, r in expected]
    return lines


# ----------------------------------------------------------------------------- job_errors
def test_base_document_and_examples_are_valid():
    assert job_errors(base()) == []
    for path in sorted(EXAMPLES.glob("*.json")):
        assert job_errors(json.loads(path.read_text())) == [], path.name


def test_enough_distinct_cases():
    assert len({c[1] for c in CASES}) >= 15
    assert len({c[2] for c in CASES}) >= 15


@pytest.mark.parametrize("case_id,text,field,word", CASES, ids=IDS)
def test_job_errors_names_the_field(case_id, text, field, word):
    doc = json.loads(text)  # NaN / Infinity are accepted by json.loads, as by the CLI
    errors = job_errors(doc)
    assert errors, "a malformed document was accepted"
    fields = [f for f, _ in errors]
    # Each document has exactly one defect, so every error must point at it.
    assert fields == [field] * len(fields), errors
    for _, reason in errors:
        assert isinstance(reason, str) and reason.strip() and "\n" not in reason
        assert "Traceback" not in reason
    if word is not None:
        assert any(word.lower() in r.lower() for _, r in errors), errors


# ----------------------------------------------------------------------------- CLI
# A `dlcc` process costs one to two seconds to start (imports), so the real console script runs on
# one case per source of errors; every case also goes through the same command in-process.
CLI_SUBPROCESS = [
    "negative-mass",  # pydantic field constraint
    "com-beyond-length",  # pydantic model validator
    "nan-tolerance",  # NaN in the JSON text
    "unknown-preset",  # literal / discriminated union
    "too-few-actuators",  # SpecError from the robot model
    "unsafe-expression",  # SpecError from the expression parser
    "unreachable-goal",  # SpecError from the inverse kinematics
    "document-not-an-object",
]
TEXTS = {c[0]: c[1] for c in CASES}
FIELDS = {c[0]: c[2] for c in CASES}


@pytest.fixture(scope="module")
def cli_results(tmp_path_factory) -> dict[str, subprocess.CompletedProcess]:
    """Run ``dlcc solve`` on the subset, a few processes at a time."""
    d = tmp_path_factory.mktemp("docs")
    for case_id in CLI_SUBPROCESS:
        (d / f"{case_id}.json").write_text(TEXTS[case_id])
    with ThreadPoolExecutor(max_workers=max(2, min(4, os.cpu_count() or 2))) as pool:
        futures = {cid: pool.submit(run_cli, f"{cid}.json", d) for cid in CLI_SUBPROCESS}
        return {cid: fut.result() for cid, fut in futures.items()}


@pytest.mark.parametrize("case_id", CLI_SUBPROCESS)
def test_cli_refuses_with_exit_2_and_one_line_per_error(cli_results, case_id):
    proc = cli_results[case_id]
    lines = assert_error_lines(proc, expected=cli_errors(json.loads(TEXTS[case_id])))
    assert any(line.startswith(f"error: {FIELDS[case_id]}: ") for line in lines)


def cli_errors(document) -> list[tuple[str, str]]:
    """What ``dlcc solve`` reports: every problem at once (the service's check without its
    limits); the solver's own first error (``job_errors``) names a field among them."""
    from app.services.validation import check

    problems = check(document, None).problems
    assert {f for f, _ in job_errors(document)} <= {f for f, _ in problems}
    return problems


def run_cli_in_process(path: Path) -> subprocess.CompletedProcess:
    from typer.testing import CliRunner

    from app.cli import app

    result = CliRunner().invoke(app, ["solve", str(path)])
    assert result.exception is None or isinstance(result.exception, SystemExit), repr(result.exception)
    return subprocess.CompletedProcess([], result.exit_code, result.stdout, result.stderr)


@pytest.mark.parametrize("case_id,text,field", [c[:3] for c in CASES], ids=IDS)
def test_cli_in_process_refuses_every_case(tmp_path, case_id, text, field):
    path = tmp_path / "doc.json"
    path.write_text(text)
    proc = run_cli_in_process(path)
    lines = assert_error_lines(proc, expected=cli_errors(json.loads(text)))
    assert any(line.startswith(f"error: {field}: ") for line in lines)


def test_cli_missing_file(tmp_path):
    proc = run_cli("missing.json", tmp_path)
    lines = assert_error_lines(proc)
    assert len(lines) == 1
    assert "missing.json" in lines[0]


def test_cli_not_json(tmp_path):
    (tmp_path / "bad.json").write_text("nope{")
    proc = run_cli("bad.json", tmp_path)
    lines = assert_error_lines(proc)
    assert len(lines) == 1
    assert "bad.json" in lines[0] and "JSON" in lines[0]


def test_cli_empty_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("empty.json").write_text("")
    lines = assert_error_lines(run_cli_in_process(Path("empty.json")))
    assert len(lines) == 1 and "empty.json" in lines[0]


@pytest.mark.parametrize(
    "dirname,content",
    [
        ("a-rather-long-directory-name-for-job-documents", None),
        ("d", '{"robot": {"type": "planar",, }'),  # short path, long JSON message
    ],
    ids=["missing-long-path", "not-json-long-message"],
)
def test_cli_file_error_is_one_line(tmp_path, dirname, content):
    d = tmp_path / dirname
    d.mkdir()
    path = d / "job.json"
    if content is not None:
        path.write_text(content)
    lines = assert_error_lines(run_cli(path.relative_to(tmp_path), tmp_path))
    assert len(lines) == 1, lines


# ----------------------------------------------------------------------------- formerly known bugs (fixed)
BAD_POWERS = ["1e200**2", "0**-1 + t", "(-8)**0.5 + t"]


@pytest.mark.parametrize("text", BAD_POWERS)
def test_job_errors_bad_constant_power(text):
    doc = base()
    doc["trajectory"]["joints"][0] = text
    assert [f for f, _ in job_errors(doc)] == ["trajectory.joints.0"]


def test_cli_bad_constant_power(tmp_path):
    doc = base()
    doc["trajectory"]["joints"][0] = "1e200**2"
    (tmp_path / "doc.json").write_text(json.dumps(doc))
    lines = assert_error_lines(run_cli_in_process(tmp_path / "doc.json"))
    assert lines[0].startswith("error: trajectory.joints.0: ")


@pytest.mark.parametrize("field,value", [("Q", [0.1, 0.1, 0.1, -1.0]), ("Q", -1.0), ("R", [1.0, 0.0]), ("R", "heavy")])
def test_weights_errors_name_a_real_field(field, value):
    doc = base()
    doc["weights"][field] = value
    errors = job_errors(doc)
    assert errors
    for f, _ in errors:
        assert re.fullmatch(rf"weights\.{field}(\.\d+)?", f), errors


@pytest.mark.parametrize(
    "path,value",
    [
        ("robot.links.0.mass", True),
        ("tolerance", "0.1"),
        ("discretization.degree", True),
        ("discretization.elements", "40"),
    ],
)
def test_booleans_and_strings_are_not_numbers(path, value):
    doc = base()
    set_(path, value)(doc)
    assert job_errors(doc), "accepted a non-number where a number is required"
