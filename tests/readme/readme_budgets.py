"""The README lines' small budgets: for every command line of README.md's bash blocks, how the README test
(test_readme_lines.py) treats it. :class:`Run`: run as written plus overrides that shrink it to seconds;
:class:`Checked`: too costly to run in the test's budget (a few minutes on 2 cores) beside a line that runs
the same code, so checked without running (its overrides compose into the app's config, each point of a
sweep; a script's options are in its ``--help``); :class:`NotRun`: this machine cannot run it (real
datasets, a GPU, the network). A README line without an entry fails the test, and so does an entry whose
line is no longer in the README: a changed README line needs its entry changed with it.

Lines run in two queues at once (each queue in order, so that a resume follows the run it resumes and the
lines of one dataset do not generate it side by side), all in one work folder that holds their
``outputs/``, ``multirun/`` and ``mlruns/`` as a user's would, with one dataset cache for the session.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path


@dataclass(frozen=True)
class Run:
    """Run the README line with ``extra`` appended and ``replace`` applied to its text (placeholders ->
    what an earlier line of the same ``queue`` made); ``env`` is added to the environment; ``check(work)``
    asserts on what the line left in the work folder."""

    queue: str
    extra: tuple[str, ...] = ()
    replace: Mapping[str, str] = field(default_factory=dict)
    env: Mapping[str, str] = field(default_factory=dict)
    check: Callable[[Path], None] | None = None


@dataclass(frozen=True)
class Checked:
    """A README line checked without running it, and why it is not run (the line or test that runs its
    code)."""

    reason: str


@dataclass(frozen=True)
class NotRun:
    """A README line this machine cannot run, and why."""

    reason: str


def _tiny_dataset(name: str, prefix: str = "dataset") -> tuple[str, ...]:
    return (
        f"{prefix}.name={name}",
        f"{prefix}.height=48",
        f"{prefix}.width=64",
        f"{prefix}.sequence_duration=0.4",
        f"{prefix}.splits.train=2",
        f"{prefix}.splits.val=1",
        f"{prefix}.splits.test=1",
    )


#: An evdepth-train job in a few seconds: 2 learning steps of windows of 5 bins, a short evaluation.
TINY_TRAIN = (
    "data.slice_len=10",
    "data.batch_size=2",
    "data.num_workers=0",
    "data.generate_workers=0",
    "loss.window=5",
    "loss.base=2",
    "trainer.max_steps=2",
    "trainer.enable_progress_bar=false",
    "trainer.enable_model_summary=false",
    "evaluate.sequences=1",
    "evaluate.max_bins=10",
    "evaluate.image_every=5",
    "evaluate.max_image_windows=1",
    "threads=1",
)
#: The smoke experiments, a little smaller still (their own dataset, shared by every smoke line).
SMOKE = (
    "trainer.max_steps=2",
    "data.generate_workers=0",
    "evaluate.max_bins=20",
    "trainer.enable_model_summary=false",
    "threads=1",
)
STREET = (*_tiny_dataset("readme_street"), *TINY_TRAIN)
#: The speed study on 16x16 images at 2 and 5 events per bin, one timed call per phase.
TINY_BENCH = (
    "bench.events_per_bin=[2,5]",
    "bench.device=[cpu]",
    "bench.num_bins=2",
    "bench.height=16",
    "bench.width=16",
    "bench.threads=1",
    "bench.isolate_cpu=false",
    "bench.timing.warmup=0",
    "bench.timing.repeats=1",
    "bench.timing.min_repeats=1",
    "bench.pipeline.enabled=false",
)
ABLATION = {"ABLATION_STEPS": "2"}
SMOKE_RUN = "outputs/readme_smoke"


def _files(*patterns: str) -> Callable[[Path], None]:
    """A check that every glob pattern matches a file in the work folder."""

    def check(work: Path) -> None:
        for pattern in patterns:
            assert list(work.glob(pattern)), f"no {pattern} in {work}"

    return check


def _loss_points(sweep: str) -> Callable[[Path], None]:
    """A check that the sweep's train_loss.csv has a point (a short sweep too: issue 32 item 4)."""

    def check(work: Path) -> None:
        (history,) = work.glob(f"multirun/ablation_{sweep}/*/train_loss.csv")
        assert len(history.read_text().splitlines()) >= 2, f"{history}: no train/loss point"

    return check


def _bench_comparison(work: Path) -> None:
    sweep = work / "multirun" / "readme_bench"
    assert (sweep / "speed_study.png").is_file()
    ratios = (sweep / "ratios.txt").read_text()
    assert "batched" in ratios and "x" in ratios, ratios


def _transfer_study(work: Path) -> None:
    from mlflow.tracking import MlflowClient

    assert list(work.glob("outputs/transfer/transfer_curves.csv")), "no outputs/transfer/transfer_curves.csv"
    client = MlflowClient(f"sqlite:///{work / 'mlruns' / 'mlflow.db'}")
    experiment = client.get_experiment_by_name("transfer_study")
    parents = [
        r for r in client.search_runs([experiment.experiment_id]) if "mlflow.parentRunId" not in r.data.tags
    ]
    names = [r.info.run_name for r in parents]
    assert names == ["transfer-synthetic_street-to-synthetic_street_blobs"], names  # not experiment=main's


#: The real DVXplorer sample the README's "your own camera" lines use as ``$REC`` (the shared data folder).
SAMPLE = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "dvxplorer_sample.aedat4"
CAMERA = {"REC": str(SAMPLE)}
CAMERA_RUN = "outputs/readme_camera"

NOT_A_USER_LINE = "sets up the environment this test runs in (PATH holds its bin/); .ci/run does it afresh"

README_LINES: dict[str, Run | Checked | NotRun] = {
    # --- Set up
    "python3 -m venv .venv && . .venv/bin/activate && pip install -e . "
    "&& evdepth-train experiment=main": NotRun(
        f"{NOT_A_USER_LINE}; its job, evdepth-train experiment=main, is checked among the examples"
    ),
    'python3 -m venv .venv && . .venv/bin/activate && pip install -e ".[dev]" && python -m pytest': NotRun(
        f"{NOT_A_USER_LINE}; the test suite itself"
    ),
    # --- Examples
    "evdepth-train experiment=smoke": Run(
        "room",
        (*SMOKE, f"hydra.run.dir={SMOKE_RUN}"),
        check=_files(f"{SMOKE_RUN}/checkpoints/last.ckpt", f"{SMOKE_RUN}/eval.json"),
    ),
    "evdepth-train experiment=main": Checked(
        "the street world's data and 11 min of training; the same offline job as experiment=smoke (run)"
    ),
    "evdepth-train experiment=smoke backend=kernel loss.geo_weight=0.1": Checked(
        "experiment=smoke (run) with another backend; the kernel trains in tests/train"
    ),
    "evdepth-train experiment=online_smoke": Run(
        "room", (*SMOKE, "schedule.heldout.every=1"), check=_files("outputs/*/*/heldout_curve.csv")
    ),
    "evdepth-train experiment=transfer_smoke": Checked(
        "four stages (~1 min): tests/train/test_train_online.py runs pretrain_online"
    ),
    "evdepth-train -m experiment=smoke loss.geo_weight=0,0.05 hydra/launcher=local_joblib": Checked(
        "two smoke runs in joblib: tests/train/test_train_sweep.py runs one, ablation_geo.sh (run) too"
    ),
    "evdepth-train experiment=smoke resume=outputs/2026-12-14/10-00-00_a1b2c3": Run(
        "room", SMOKE, replace={"outputs/2026-12-14/10-00-00_a1b2c3": SMOKE_RUN}
    ),
    "evdepth-train experiment=online_smoke resume=outputs/2026-12-14/11-00-00_d4e5f6": Checked(
        "the online resume: tests/train/test_train_online.py kills and resumes online runs"
    ),
    "evdepth-train experiment=transfer_smoke resume=outputs/2026-12-14/12-00-00_f7a8b9": Checked(
        "the pretrain_online resume: tests/train/test_train_online.py kills and resumes one"
    ),
    "evdepth-eval ckpt=outputs/.../checkpoints/last.ckpt": Run(
        "room",
        (
            "dataset.name=smoke",
            "dataset.height=64",
            "dataset.width=80",
            "dataset.sequence_duration=0.6",
            "dataset.splits.train=4",
            "dataset.splits.val=1",
            "dataset.splits.test=1",
            "backend=batched",
            "max_sequences=1",
            "max_bins=20",
            "images.every=2",
            "images.max_windows=1",
            "num_workers=0",
            "threads=1",
        ),
        replace={"outputs/...": SMOKE_RUN},
        check=_files("outputs/*/*/tables.md", "outputs/*/*/images/seq000_w*_summary.png"),
    ),
    "evdepth-data dataset=synthetic_checker dataset.splits.train=20": Run(
        "room",
        (*_tiny_dataset("readme_checker"), "num_workers=0", "preview.sequences=1", "preview.bins=2"),
        check=_files("outputs/*/*/preview/train_seq0000.png"),
    ),
    "evdepth-bench -m bench.backend=batched,kernel": Run(
        "street", (*TINY_BENCH, "hydra.sweep.dir=multirun/readme_bench"), check=_bench_comparison
    ),
    "evdepth-fly experiment=fly_smoke": Checked(
        "flies 4 modes (~1.5 min): tests/fly/test_fly_app.py flies every mode"
    ),
    "evdepth-train experiment=fly_pretrain": Checked(
        "the flight world's data and 30 min of training; the offline job of experiment=smoke (run)"
    ),
    "mlflow ui --backend-store-uri sqlite:///mlruns/mlflow.db": NotRun(
        "a web server that runs until it is stopped; the store it reads is written by the lines above"
    ),
    # --- Benchmarks and device checks
    "bash jobs/speed_study.sh": Run(
        "street",
        ("bench.backend=[batched,kernel]", *TINY_BENCH),
        check=_files("outputs/speed_study/*/ratios.txt"),
    ),
    "python jobs/bench_kernel.py --out outputs/bench_kernel.csv": Run(
        "street",
        ("--events-per-bin", "100", "--threads", "1", "--repeats", "1"),
        check=_files("outputs/bench_kernel.csv"),
    ),
    "python jobs/bench_kernel_isa.py --out outputs/bench_kernel_isa": NotRun(
        "compiles the C++ op once per SIMD build (a minute each on 2 cores); "
        "tests/backends/test_kernel_isa_builds.py builds and checks them"
    ),
    "python jobs/bench_online.py --out outputs/bench_online.csv": Checked(
        "generates data and times online steps (~20 s); experiment=online_smoke (run) takes online steps"
    ),
    "python jobs/bench_sim.py --out outputs/bench_sim.csv": Run(
        "street",
        ("--n", "1", "--height", "48", "--width", "64", "--duration", "0.2"),
        check=_files("outputs/bench_sim.csv"),
    ),
    "python jobs/bench_data.py --out outputs/bench_data.csv": Checked(
        "generates a dataset and times reading it (~20 s); the readers run in every training line"
    ),
    "python jobs/bench_convert.py --out outputs/bench_convert.csv": Run(
        "street", ("--events", "20000"), check=_files("outputs/bench_convert.csv")
    ),
    "python jobs/bench_model.py --out outputs/bench_model.csv": Checked(
        "times the network at several sizes (minutes); tests/model runs the network"
    ),
    "python jobs/bench_fly.py --out outputs/bench_fly.csv": Checked(
        "flies (~1 min); tests/fly/test_fly_app.py flies"
    ),
    "python jobs/build_kernels.py": Run("street"),
    "python jobs/gpu_check.py": NotRun(
        "needs a CUDA GPU (without one it refuses in one line, exit status 2)"
    ),
    "python jobs/gpu_speed_study.py --out gpu_speed_study.csv": NotRun(
        "needs a CUDA GPU (without one it refuses in one line: tests/bench/test_bench_shared_api.py)"
    ),
    "python jobs/depth_observability.py --datasets synthetic_street synthetic_flight --bases 5 10": Run(
        "street",
        (
            "--sequences",
            "1",
            "--threads",
            "1",
            "dataset.height=48",
            "dataset.width=64",
            "dataset.sequence_duration=0.4",
            "dataset.splits.test=1",
            "num_workers=0",
        ),
    ),
    "python jobs/check_loss_curve.py --out outputs/check_loss_curve": Checked(
        "50 learning steps twice at 128x160 (minutes): its check holds at that size, not at a tiny one"
    ),
    # --- Experiment recipes: each sweep cut to one point (a later value of a swept key replaces the sweep)
    "bash jobs/ablation_backend.sh": Checked(
        "two sweeps, naive included (minutes): the same run_sweep / run_ablation as ablation_geo.sh (run)"
    ),
    "bash jobs/ablation_geo.sh": Run(
        "street", (*STREET, "loss.geo_weight=0.05"), env=ABLATION, check=_loss_points("geo")
    ),
    "bash jobs/ablation_window.sh": Checked(
        "the same run_ablation as ablation_geo.sh (run), other swept keys"
    ),
    "bash jobs/ablation_motion.sh": Checked(
        "the same run_ablation as ablation_geo.sh (run), other swept keys"
    ),
    "bash jobs/ablation_lr.sh": Checked("the same run_ablation as ablation_geo.sh (run), other swept keys"),
    "bash jobs/diagnostics.sh": Checked("the same run_ablation as ablation_geo.sh (run), other swept keys"),
    "python jobs/transfer_study.py": Run(
        "street",
        (
            "--out",
            "outputs/transfer",
            "--minutes",
            "1",
            "--stream-sequences",
            "1",
            "--passes",
            "1",
            "--every",
            "1",
            "--windows",
            "2",
            *STREET,
            *_tiny_dataset("readme_street_blobs", "schedule.stream_dataset"),
            "schedule.heldout.sequences=1",
            "schedule.heldout.max_bins=10",
        ),
        check=_transfer_study,
    ),
    "python jobs/fly_study.py": Checked(
        "pre-training and flights (minutes): experiment=fly_pretrain and evdepth-fly, checked above"
    ),
    "evdepth-eval run_id=<mlflow run id> backend=kernel": Checked(
        "the checkpoint artifact of an MLflow run: tests/eval/test_eval_of_training_run.py evaluates one"
    ),
    "evdepth-infer ckpt=outputs/.../checkpoints/last.ckpt data_path=<seq.h5 or folder>": Checked(
        "the same app as the camera lines below (run) on a sequence file: tests/infer runs data_path="
    ),
    "python jobs/bench_raw_decoders.py --out outputs/bench_raw_decoders.csv": Checked(
        "decodes 5 M events with four decoders (minutes): tests/data/sources/test_prophesee.py decodes"
    ),
    "python jobs/bench_infer.py --out outputs/bench_infer.csv": Checked(
        "times evdepth-infer over 250 bins: the camera lines below (run) run the same loop"
    ),
    # --- Recordings of one's own camera
    "evdepth-data dataset=aedat4 dataset.path=<recording.aedat4>": Checked(
        "the camera lines below (run) convert the real sample; tests/data/sources/test_aedat4.py too"
    ),
    "evdepth-data dataset=prophesee dataset.path=<recording.raw>": Checked(
        "tests/data/sources/test_prophesee.py converts a RAW file through evdepth-data"
    ),
    "evdepth-data dataset=rosbag dataset.path=<bag> dataset.events_topic=/dvs/events": Checked(
        "tests/data/sources/test_rosbag.py converts bags through evdepth-data"
    ),
    "evdepth-data dataset=rosbag_mvsec dataset.path=outdoor_day2_data.bag "
    "dataset.gt_path=outdoor_day2_gt.bag": Checked(
        "tests/data/sources/test_rosbag.py converts an MVSEC-layout bag pair through evdepth-data"
    ),
    "REC=../shared/data/dvxplorer_sample.aedat4": NotRun(
        "a shell assignment: the lines below get REC (the same sample) in their environment"
    ),
    "evdepth-data dataset=aedat4 dataset.path=$REC dataset.subsample=2": Run(
        "camera",
        ("num_workers=0", "preview.sequences=1", "preview.bins=2"),
        env=CAMERA,
        check=_files("outputs/*/*/preview/train_seq0000.png"),
    ),
    "evdepth-train dataset=aedat4 dataset.path=$REC dataset.subsample=2 evaluate.split=train "
    "data.slice_len=20 data.batch_size=2 trainer.max_steps=20": Run(
        "camera",
        (
            "trainer.max_steps=2",
            "data.num_workers=0",
            "evaluate.max_bins=10",
            "evaluate.max_image_windows=1",
            "trainer.enable_progress_bar=false",
            "threads=1",
            f"hydra.run.dir={CAMERA_RUN}",
        ),
        env=CAMERA,
        check=_files(f"{CAMERA_RUN}/checkpoints/last.ckpt", f"{CAMERA_RUN}/eval.json"),
    ),
    "evdepth-train schedule=online dataset=aedat4 dataset.path=$REC dataset.subsample=2 evaluate.split=train "
    "schedule.stream.sequences=1 schedule.heldout.split=train": Checked(
        "one online pass over the sample (~1 min): experiment=online_smoke (run) learns online on a stream"
    ),
    "evdepth-infer ckpt=outputs/<date>/<time>_<id>/checkpoints/last.ckpt dataset=aedat4 dataset.path=$REC "
    "dataset.subsample=2": Run(
        "camera",
        ("max_bins=20", "png_every=10", "num_workers=0", "progress=false"),
        replace={"outputs/<date>/<time>_<id>": CAMERA_RUN},
        env=CAMERA,
        check=_files("outputs/*/*/videos/dvxplorer_sample.mp4", "outputs/*/*/frames/dvxplorer_sample/*.png"),
    ),
    "evdepth-infer ckpt=<...>/last.ckpt dataset=aedat4 dataset.path=$REC dataset.subsample=2 "
    "+live=true": Checked(
        "streams to a Rerun viewer: tests/infer writes the same stream to a .rrd file and reads it back"
    ),
    # --- Real event datasets: files this machine does not have
    **{
        line: NotRun("needs the recorded dataset (not on this machine); tests/data/sources/ read its layout")
        for line in (
            "evdepth-data dataset=mvsec dataset.root=<folder>",
            "evdepth-train experiment=mvsec data_root=<folder>",
            "evdepth-eval ckpt=<run>/checkpoints/last.ckpt dataset=mvsec dataset.root=<folder>",
            "evdepth-eval ckpt=<ckpt> dataset=dsec dataset.root=<folder> split=train",
            "evdepth-eval ckpt=<ckpt> dataset=dsec dataset.root=<folder> split=val "
            "disparity.approx_ratio=<ratio> "
            "disparity.city_scales='{interlaken: 20.2, thun: 33.9, zurich_city: 28.6}'",
            "evdepth-eval ckpt=<ckpt> dataset=dsec dataset.root=<folder> split=test "
            "disparity.approx_ratio=<ratio> "
            "submission.dir=dsec_submission submission.timestamps=<folder>/test_disparity_timestamps",
        )
    },
}
