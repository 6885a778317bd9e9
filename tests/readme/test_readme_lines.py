"""Every command line of README.md runs as written (with the small budgets of readme_budgets.py) or, where
that costs too much beside a line that runs the same code, is checked without running (its overrides
compose, its options exist); its Python snippet runs as pasted. A README line that stops working fails here.

The lines run from one work folder (``jobs/`` linked into it, as a user runs them from the repository
root), with this interpreter's ``bin/`` first on PATH (the activated virtual env of the README) and one
dataset cache for the session (``EVDEPTH_DATA_DIR``).
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import runpy
import shlex
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from hydra import compose, initialize_config_module
from readme_budgets import README_LINES, Checked, NotRun, Run

REPO = Path(__file__).resolve().parents[2]
README = REPO / "README.md"
#: The most one line may take (a hung line fails instead of stalling the suite).
LINE_TIMEOUT_S = 300


def readme_commands(text: str) -> list[str]:
    """The command lines of the ``bash`` blocks of ``text``, in order and without repeats: continuation
    lines joined, comments (whole lines and `` # ...`` after a command) dropped, whitespace collapsed."""
    commands: list[str] = []
    for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S):
        for line in block.replace("\\\n", " ").splitlines():
            command = " ".join(re.sub(r"\s+#\s.*$", "", line).split())
            if command and not command.startswith("#") and command not in commands:
                commands.append(command)
    return commands


def readme_snippets(text: str) -> list[str]:
    """The ``python`` blocks of ``text``."""
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_readme_parsing_joins_continuations_and_drops_comments():
    text = "x\n```bash\n# a comment\na b=1   # what it does\nc \\\n    d   # more\na b=1\n```\n"
    assert readme_commands(text) == ["a b=1", "c d"]


def test_every_readme_line_is_run_or_listed_with_a_reason():
    commands = readme_commands(README.read_text())
    missing = [c for c in commands if c not in README_LINES]
    stale = [c for c in README_LINES if c not in commands]
    assert not missing, f"README lines without an entry in tests/readme/readme_budgets.py: {missing}"
    assert not stale, f"entries of readme_budgets.py whose line is no longer in README.md: {stale}"
    assert all(entry.reason for entry in README_LINES.values() if isinstance(entry, NotRun | Checked))


def _environment(work: Path, cache: Path, extra: dict[str, str]) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}  # the README's default store
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    return env | {"EVDEPTH_DATA_DIR": str(cache), "PYTHONUNBUFFERED": "1"} | extra


def _run_line(command: str, entry: Run, work: Path, cache: Path) -> tuple[str, float, str | None]:
    """Run one README line; returns (command, seconds, failure or None)."""
    for old, new in entry.replace.items():
        command = command.replace(old, new)
    full = " ".join([command, *map(shlex.quote, entry.extra)])
    start = time.perf_counter()
    try:
        proc = subprocess.run(
            ["bash", "-c", full],
            cwd=work,
            env=_environment(work, cache, dict(entry.env)),
            capture_output=True,
            text=True,
            timeout=LINE_TIMEOUT_S,
        )
    except subprocess.TimeoutExpired:
        return command, time.perf_counter() - start, f"{full}: still running after {LINE_TIMEOUT_S} s"
    seconds = time.perf_counter() - start
    if proc.returncode != 0:
        return (
            command,
            seconds,
            f"{full}: exit {proc.returncode}\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}",
        )
    if entry.check is not None:
        try:
            entry.check(work)
        except AssertionError as e:
            return command, seconds, f"{full}: {e}"
    return command, seconds, None


def _run_queue(lines: list[tuple[str, Run]], work: Path, cache: Path) -> list[tuple[str, float, str | None]]:
    return [_run_line(command, entry, work, cache) for command, entry in lines]


@pytest.mark.slow
def test_readme_lines_run_as_written(tmp_path):
    work, cache = tmp_path / "work", tmp_path / "data_cache"
    work.mkdir()
    (work / "jobs").symlink_to(REPO / "jobs")  # `bash jobs/...` and `python jobs/...` from the work folder
    commands = readme_commands(README.read_text())
    queues: dict[str, list[tuple[str, Run]]] = {}
    for command in commands:
        entry = README_LINES[command]
        if isinstance(entry, Run):
            queues.setdefault(entry.queue, []).append((command, entry))
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = [
            r for done in pool.map(lambda q: _run_queue(q, work, cache), queues.values()) for r in done
        ]
    timings = "\n".join(f"{seconds:6.1f} s  {command}" for command, seconds, _ in results)
    print(f"README lines run ({len(results)}):\n{timings}")
    failures = [failure for _, _, failure in results if failure]
    assert not failures, "\n\n".join(failures)


def test_readme_python_snippet_runs_as_pasted(tmp_path):
    (snippet,) = readme_snippets(README.read_text())
    proc = subprocess.run(
        [sys.executable, "-c", snippet + "\nassert flows.grad is not None and loss.ndim == 0\n"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=LINE_TIMEOUT_S,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]


#: The config of each Hydra app of the README.
APP_CONFIGS = {
    "evdepth-train": "train",
    "evdepth-eval": "eval",
    "evdepth-data": "data",
    "evdepth-bench": "bench",
    "evdepth-fly": "fly",
    "evdepth-infer": "infer",
}
#: A README placeholder (``<folder>``, ``<recording.raw>``, ``<...>``): composed as a plain value.
PLACEHOLDER = re.compile(r"<[^<>\s]*(?: [^<>\s]+)*>")


def sweep_points(overrides: list[str]) -> list[list[str]]:
    """The overrides of each job of a sweep worth composing: every value of every swept key (``k=a,b``;
    commas inside brackets are a list, not a sweep) with the other swept keys at their first value."""
    values = []
    for override in overrides:
        key, _, value = override.partition("=")
        parts = re.split(r",(?![^\[]*\])", value) if "=" in override else [value]
        values.append([f"{key}={v}" for v in parts] if len(parts) > 1 else [override])
    first = [v[0] for v in values]
    points = [first]
    for i, options in enumerate(values):
        points += [[*first[:i], option, *first[i + 1 :]] for option in options[1:]]
    return points


def _compose_points(config: str, overrides: list[str]) -> None:
    with initialize_config_module(config_module="evdepth.conf", version_base="1.3"):
        for point in sweep_points(overrides):
            compose(config_name=config, overrides=point)


def _recipe_sweeps(script: Path) -> list[list[str]]:
    """The overrides of every ``run_ablation`` / ``run_sweep`` call of an ablation recipe, as the shared
    jobs/ablation_common.sh passes them to evdepth-train (run_ablation: the main job with a step budget)."""
    sweeps = []
    for line in script.read_text().replace("\\\n", " ").splitlines():
        tokens = shlex.split(line, comments=True)
        if tokens and tokens[0] in ("run_ablation", "run_sweep"):
            overrides = [t for t in tokens[2:] if t != "$@"]
            budget = ["experiment=main", "trainer.max_steps=600"] if tokens[0] == "run_ablation" else []
            sweeps.append([*budget, *overrides])
    return sweeps


def check_without_running(command: str) -> None:
    """The check of a :class:`Checked` line: a Hydra app's overrides compose (every point of a sweep), an
    ablation recipe's sweeps compose, a jobs/ script's ``--help`` works and names the line's options."""
    command = PLACEHOLDER.sub("placeholder", command).replace("$REC", "recording.aedat4")
    tokens = shlex.split(command)
    if tokens[0] in APP_CONFIGS:
        _compose_points(APP_CONFIGS[tokens[0]], [t for t in tokens[1:] if t != "-m"])
    elif tokens[0] == "bash":
        sweeps = _recipe_sweeps(REPO / tokens[1])
        assert sweeps, f"{tokens[1]}: no run_ablation / run_sweep call"
        for overrides in sweeps:
            _compose_points("train", overrides)
    elif tokens[0] == "python":
        script = REPO / tokens[1]
        out = io.StringIO()
        argv = sys.argv
        try:
            sys.argv = [str(script), "--help"]
            with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as stop:
                runpy.run_path(str(script), run_name="__main__")
        finally:
            sys.argv = argv
        assert stop.value.code in (0, None), f"{command}: --help exited {stop.value.code}"
        options = [t.split("=")[0] for t in tokens[2:] if t.startswith("--")]
        missing = [o for o in options if o not in out.getvalue()]
        assert not missing, f"{command}: options {missing} are not in its --help"
    else:
        raise AssertionError(f"{command}: no way to check this line without running it")


CHECKED = [command for command, entry in README_LINES.items() if isinstance(entry, Checked)]


def test_sweep_points_cover_every_value_once():
    assert sweep_points(["a=1,2", "b=[3,4]", "c=5,6,7"]) == [
        ["a=1", "b=[3,4]", "c=5"],
        ["a=2", "b=[3,4]", "c=5"],
        ["a=1", "b=[3,4]", "c=6"],
        ["a=1", "b=[3,4]", "c=7"],
    ]


@pytest.mark.parametrize("command", CHECKED)
def test_readme_lines_too_costly_to_run_are_checked(command):
    check_without_running(command)


def test_the_check_without_running_catches_a_renamed_key():
    with pytest.raises(Exception, match="no_such_key"):
        check_without_running("evdepth-train experiment=smoke schedule.no_such_key=1")
    with pytest.raises(AssertionError, match="--no-such-option"):
        check_without_running("python jobs/bench_sim.py --no-such-option 1")
