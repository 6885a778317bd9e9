"""``evdepth-bench``: the CM speed study (the paper's Figure 2) and the whole-pipeline view.

Examples::

    evdepth-bench                                                   # full study: CPU, and CUDA if present
    evdepth-bench bench.backend=[batched,kernel] bench.events_per_bin=[10000,100000]
    evdepth-bench -m bench.backend=batched,kernel   # one job per backend, compared in the sweep folder

Outputs in the Hydra run dir: ``speed_study.csv`` (one row per case and phase, see
:mod:`evdepth.bench.records`), ``speed_study.png`` (runtime, memory, speed-up vs events per bin),
``pipeline.png`` (one online learning step by phase), ``ratios.txt`` (kernel vs the other backends) and,
if any case was skipped or failed, ``cases_not_measured.txt``. ``extra_csv=[a.csv,...]`` merges the rows of
earlier runs (e.g. ``jobs/gpu_speed_study.py`` on a GPU machine) into this run's table and figures. All
of them and the resolved config are logged to one MLflow run (:mod:`evdepth.tracking`); the kernel's
speed-ups are logged as metrics (step = events per bin).

A sweep (``-m``) runs one job per value, each measuring its own cases in its own folder and MLflow run, as
Hydra does; :class:`SweepComparison` (a Hydra callback) then merges the jobs' CSVs into the sweep folder
and writes the same figures and ``ratios.txt`` there, and logs them to one more MLflow run (named
``comparison of <n> jobs``): ``-m bench.backend=batched,kernel`` compares the two backends. The jobs run
one after another (the basic launcher), so their timings do not disturb each other.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

import hydra
import mlflow
from hydra.core.hydra_config import HydraConfig
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from evdepth.atomic import atomic_path
from evdepth.bench.figure import EventRateBand, plot_cm_study, plot_pipeline
from evdepth.bench.records import Measurement, read_csv, write_csv
from evdepth.bench.study import StudyResult, cuda_unavailable_reason, run_study
from evdepth.bench.study_config import StudyConfig, study_config_from_dict
from evdepth.bench.summary import format_ratios, kernel_ratios
from evdepth.tracking import tracked_run


def _write_text(path: Path, text: str) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return path


def write_outputs(result: StudyResult, cfg: DictConfig, run_dir: Path) -> list[Path]:
    """Write the CSV, figures and text summaries of ``result`` into ``run_dir``; returns their paths."""
    run_dir.mkdir(parents=True, exist_ok=True)
    bands = [EventRateBand(**b) for b in OmegaConf.to_container(cfg.figure.dataset_bands, resolve=True)]
    written = [write_csv(result.rows, run_dir / "speed_study.csv")]
    if any(r.study == "cm" for r in result.rows):
        written.append(
            plot_cm_study(
                result.rows, run_dir / "speed_study.png", bands, cfg.figure.bin_duration_s, cfg.figure.dpi
            )
        )
    if any(r.study == "pipeline" for r in result.rows):
        written.append(plot_pipeline(result.rows, run_dir / "pipeline.png", cfg.figure.dpi))
    ratios = kernel_ratios(result.rows, phases=("warp+splat", "backward", "total"))
    if ratios:
        written.append(_write_text(run_dir / "ratios.txt", format_ratios(ratios) + "\n"))
    notes = [
        f"skipped {c.study} {c.backend} {c.device} {c.events_per_bin}: {why}" for c, why in result.skipped
    ]
    notes += [
        f"FAILED {f.case.study} {f.case.backend} {f.case.device} {f.case.events_per_bin}: {f.reason}"
        for f in result.failures
    ]
    if notes:
        written.append(_write_text(run_dir / "cases_not_measured.txt", "\n".join(notes) + "\n"))
    return written


def _tracking(cfg: DictConfig, run_name: str, tags: dict[str, str]) -> contextlib.AbstractContextManager:
    if not cfg.mlflow.enabled:
        return contextlib.nullcontext()
    return tracked_run(
        cfg.mlflow.experiment,
        run_name=cfg.mlflow.run_name or run_name,
        params=OmegaConf.to_container(cfg, resolve=True),
        tags={**tags, "app": "evdepth-bench"},
        tracking_uri=cfg.mlflow.tracking_uri,
    )


def _log_outputs(result: StudyResult, written: list[Path], run_dir: Path) -> None:
    """Log ``written``, the run's Hydra config and the kernel's ratios to the active MLflow run."""
    for path in written:
        mlflow.log_artifact(str(path))
    hydra_config = run_dir / ".hydra" / "config.yaml"
    if hydra_config.is_file():
        mlflow.log_artifact(str(hydra_config), artifact_path="config")
    for r in kernel_ratios(result.rows):
        mlflow.log_metric(f"speedup_vs_{r.other}_{r.device}_{r.phase}", r.speedup, step=r.events_per_bin)
        if r.memory_ratio is not None:
            mlflow.log_metric(
                f"memory_ratio_vs_{r.other}_{r.device}_{r.phase}", r.memory_ratio, step=r.events_per_bin
            )
    mlflow.log_metric("cases_failed", len(result.failures))


def run(cfg: DictConfig, run_dir: Path) -> tuple[StudyResult, list[Path]]:
    """Run the study of ``cfg.bench``, write its outputs into ``run_dir`` and log them to MLflow."""
    config: StudyConfig = study_config_from_dict(OmegaConf.to_container(cfg.bench, resolve=True))
    # The devices measured: a CUDA the study will skip (no GPU here) is not in the run's name and tags.
    measured = [d for d in config.cm.device if d != "cuda" or cuda_unavailable_reason() is None]
    backends, devices = ",".join(config.cm.backend), ",".join(measured)
    run_name = f"{'+'.join(config.cm.backend)} {'+'.join(measured)}"
    with _tracking(cfg, run_name, {"backend": backends, "device": devices}):
        result = run_study(config, on_case_done=lambda rows: write_csv(rows, run_dir / "speed_study.csv"))
        for extra in cfg.extra_csv or []:
            result.rows.extend(read_csv(Path(extra).expanduser()))
        written = write_outputs(result, cfg, run_dir)
        if cfg.mlflow.enabled:
            _log_outputs(result, written, run_dir)
    return result, written


def _case_key(row: Measurement) -> tuple:
    return row.study, row.backend, row.device, row.events_per_bin, row.phase


def compare_sweep(cfg: DictConfig, sweep_dir: Path) -> list[Path]:
    """Merge the ``speed_study.csv`` of every job folder of ``sweep_dir`` into one comparison there (CSV,
    figures, ``ratios.txt``, the jobs' ``cases_not_measured.txt`` lines), logged to one MLflow run; returns
    the files written (none with fewer than 2 jobs). A study (``cm``, ``pipeline``) of which two jobs
    measured the same case — e.g. the pipeline study, which ``bench.backend`` does not change, or any study
    in a sweep of ``bench.threads`` — is left out with a line saying so: one figure cannot show both."""
    job_csvs = sorted(sweep_dir.glob("*/speed_study.csv"))
    if len(job_csvs) < 2:
        return []
    jobs = [read_csv(path) for path in job_csvs]
    rows = []
    for study in sorted({r.study for job in jobs for r in job}):
        cases = [{_case_key(r) for r in job if r.study == study} for job in jobs]
        if sum(len(c) for c in cases) > len(set().union(*cases)):
            print(
                f"evdepth-bench: {sweep_dir}: the {study} study measured the same cases in several jobs "
                f"(the sweep does not change them): not in the comparison, see each job's figures"
            )
            continue
        rows += [r for job in jobs for r in job if r.study == study]
    if not rows:
        return []
    notes = [
        line
        for path in job_csvs
        if (path.parent / "cases_not_measured.txt").is_file()
        for line in (path.parent / "cases_not_measured.txt").read_text().splitlines()
    ]
    result = StudyResult(rows, [], [])
    tags = {"backend": ",".join(sorted({r.backend for r in rows})), "role": "sweep comparison"}
    # The sweep's config without its hydra node (a job's keys there, e.g. hydra.job.num, are unset now).
    cfg = OmegaConf.masked_copy(cfg, [key for key in cfg if key != "hydra"])
    with _tracking(cfg, f"comparison of {len(job_csvs)} jobs", tags):
        written = write_outputs(result, cfg, sweep_dir)
        if notes:
            written.append(_write_text(sweep_dir / "cases_not_measured.txt", "\n".join(notes) + "\n"))
        if cfg.mlflow.enabled:
            _log_outputs(result, written, sweep_dir)
    return written


class SweepComparison(Callback):
    """At the end of an ``evdepth-bench -m`` sweep: :func:`compare_sweep` over its job folders."""

    def on_multirun_end(self, config: DictConfig, **kwargs: object) -> None:
        sweep_dir = Path(config.hydra.sweep.dir)
        written = compare_sweep(config, sweep_dir)
        if written:
            print(f"the sweep's jobs compared in {sweep_dir}:")
            for path in written:
                print(f"  {path}")
            ratios = kernel_ratios(read_csv(sweep_dir / "speed_study.csv"))
            if ratios:
                print(format_ratios(ratios))


@hydra.main(version_base="1.3", config_path="pkg://evdepth.conf", config_name="bench")
def main(cfg: DictConfig) -> None:
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    result, written = run(cfg, run_dir)
    print(
        f"{len(result.rows)} measurements, {len(result.skipped)} cases skipped, "
        f"{len(result.failures)} failed; outputs in {run_dir}:"
    )
    for path in written:
        print(f"  {path}")
    ratios = kernel_ratios(result.rows)
    if ratios:
        print(format_ratios(ratios))
    if result.failures:
        raise SystemExit(f"{len(result.failures)} case(s) failed: see {run_dir / 'cases_not_measured.txt'}")


if __name__ == "__main__":
    main()
