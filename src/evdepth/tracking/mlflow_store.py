"""The MLflow tracking store of evdepth runs (docs/design.md §10): where it is, the experiment, one run.

Store resolution (:func:`resolve_tracking_uri`): an explicit ``tracking_uri`` argument, else the environment
variable ``MLFLOW_TRACKING_URI`` (any MLflow URI: ``sqlite:///…``, ``http://host:5000``, ``databricks``…),
else an embedded SQLite store in a project-local folder, ``sqlite:///<abs>/mlruns/mlflow.db`` with
``<abs>/mlruns`` under the current working directory (the launch directory: evdepth's Hydra apps do not
change it). New experiments of an embedded SQLite store get the absolute artifact location
``<abs>/mlruns/artifacts/<experiment name>``, so runs do not depend on the directory they were started from.

An HTTP store's calls are bounded by MLflow's own retry and timeout variables, which
:func:`configure_http` sets from the ``logger.http`` config before any client is made (MLflow's defaults,
7 retries with exponential backoff and 120 s per request, stall a job for many minutes per call to a
server that went away).

The first use of a fresh SQLite store runs MLflow's database migrations (a few seconds). Parallel jobs
(a Hydra multirun) may open the same store at once: for a local SQLite file the first opening and the
experiment creation are serialised by a lock file next to the database, and for any store an "already
exists" answer to the creation is caught and the experiment re-read.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import urllib.error
import urllib.request
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import mlflow
from mlflow.exceptions import MlflowException
from mlflow.tracking import MlflowClient

from evdepth.checks import check_int, check_number
from evdepth.errors import TrackingStoreError

TRACKING_URI_ENV = "MLFLOW_TRACKING_URI"
STORE_DIRNAME = "mlruns"
DATABASE_NAME = "mlflow.db"
ARTIFACTS_DIRNAME = "artifacts"
#: Seconds to wait for an HTTP tracking server to answer the reachability check.
HTTP_CHECK_TIMEOUT_S = 5.0
#: MLflow's limit on the length of a parameter value; longer values are cut and marked.
MAX_PARAM_LENGTH = 6000
_SQLITE_PREFIX = "sqlite:///"
#: ``logger.http`` keys -> MLflow's environment variables for its HTTP client (read at every request) and the
#: bounds MLflow accepts (it caps retries at 10 and the backoff factor at 120; both are integers).
HTTP_SETTINGS = {
    "max_retries": ("MLFLOW_HTTP_REQUEST_MAX_RETRIES", 0, 10),
    "timeout_s": ("MLFLOW_HTTP_REQUEST_TIMEOUT", 1, None),
    "backoff_factor": ("MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR", 0, 120),
}
HTTP_JITTER_ENV = "MLFLOW_HTTP_REQUEST_BACKOFF_JITTER"


def default_tracking_uri(root: str | os.PathLike | None = None) -> str:
    """``sqlite:///<abs root>/mlflow.db``; ``root`` defaults to ``<cwd>/mlruns``."""
    root = Path(root if root is not None else Path.cwd() / STORE_DIRNAME).expanduser().resolve()
    return f"{_SQLITE_PREFIX}{root / DATABASE_NAME}"


def resolve_tracking_uri(tracking_uri: str | None = None) -> str:
    """The store: ``tracking_uri``, else ``$MLFLOW_TRACKING_URI``, else :func:`default_tracking_uri`."""
    return tracking_uri or os.environ.get(TRACKING_URI_ENV) or default_tracking_uri()


def configure_http(logger_cfg: Mapping[str, Any]) -> None:
    """Set MLflow's HTTP retries, timeout and backoff from ``logger_cfg["http"]``: ``max_retries``,
    ``timeout_s`` [s per request], ``backoff_factor`` [s, doubled per retry], ``backoff_jitter`` [s]; a null
    or missing key leaves MLflow's setting as it is. Call before a client talks to an HTTP store."""
    http = logger_cfg.get("http") or {}
    for key, (env, low, high) in HTTP_SETTINGS.items():
        value = check_int(f"logger.http.{key}", key, http.get(key), low=low, high=high, allow_none=True)
        if value is not None:
            os.environ[env] = str(value)
    jitter = check_number(
        "logger.http.backoff_jitter", "backoff_jitter", http.get("backoff_jitter"), low=0, allow_none=True
    )
    if jitter is not None:
        os.environ[HTTP_JITTER_ENV] = str(jitter)


def sqlite_database_path(tracking_uri: str) -> Path | None:
    """The database file of a local ``sqlite:///`` URI (absolute path), else None."""
    if not tracking_uri.startswith(_SQLITE_PREFIX):
        return None
    path = tracking_uri[len(_SQLITE_PREFIX) :].split("?", 1)[0]
    if path in ("", ":memory:"):
        return None
    return Path(path)


def _check_reachable(tracking_uri: str) -> None:
    db = sqlite_database_path(tracking_uri)
    if db is not None:
        try:
            db.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise TrackingStoreError(
                f"MLflow tracking URI {tracking_uri!r}: cannot create the folder of its SQLite database "
                f"{db.parent}: {exc}"
            ) from exc
        return
    if tracking_uri.startswith(("http://", "https://")):
        try:
            with urllib.request.urlopen(tracking_uri.rstrip("/") + "/health", timeout=HTTP_CHECK_TIMEOUT_S):
                pass
        except urllib.error.HTTPError:
            return  # the server answered, even if not with 200: it is reachable
        except (urllib.error.URLError, OSError) as exc:
            reason = getattr(exc, "reason", exc)
            raise TrackingStoreError(
                f"MLflow tracking URI {tracking_uri!r} is unreachable ({reason}). Start the server, set "
                f"{TRACKING_URI_ENV} to a reachable store, or unset it to use the local SQLite store "
                f"{default_tracking_uri()!r}."
            ) from exc


@contextlib.contextmanager
def _store_lock(tracking_uri: str) -> Iterator[None]:
    """Serialise the first opening of a local SQLite store between processes (no-op for other stores)."""
    db = sqlite_database_path(tracking_uri)
    if db is None:
        yield
        return
    try:
        import fcntl
    except ImportError:  # not POSIX: rely on the "already exists" handling alone
        yield
        return
    with open(db.with_name(db.name + ".lock"), "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def _artifact_location(tracking_uri: str, name: str) -> str | None:
    db = sqlite_database_path(tracking_uri)
    if db is None:
        return None  # the store's own default (e.g. the server's artifact root)
    return (db.parent / ARTIFACTS_DIRNAME / name).as_uri()


def open_experiment(name: str, tracking_uri: str | None = None) -> str:
    """Return the id of experiment ``name`` in the store, creating it if missing (safe under parallel calls).

    Raises :class:`TrackingStoreError` naming the URI when the store is unreachable or unusable.
    """
    uri = resolve_tracking_uri(tracking_uri)
    _check_reachable(uri)
    try:
        with _store_lock(uri):
            client = MlflowClient(tracking_uri=uri)
            experiment = client.get_experiment_by_name(name)
            if experiment is not None:
                return experiment.experiment_id
            try:
                return client.create_experiment(name, artifact_location=_artifact_location(uri, name))
            except MlflowException as exc:
                if exc.error_code != "RESOURCE_ALREADY_EXISTS" and "already exists" not in str(exc):
                    raise
            experiment = client.get_experiment_by_name(name)  # created by a parallel job meanwhile
            if experiment is None:
                raise TrackingStoreError(
                    f"MLflow tracking URI {uri!r}: experiment {name!r} reported as "
                    "existing but cannot be read"
                )
            return experiment.experiment_id
    except TrackingStoreError:
        raise
    except Exception as exc:  # MLflow and SQLAlchemy raise many types; all mean "this store is unusable"
        raise TrackingStoreError(f"MLflow tracking URI {uri!r}: {type(exc).__name__}: {exc}") from exc


def flatten_params(values: Mapping[str, Any], prefix: str = "") -> dict[str, str]:
    """Flatten nested mappings to ``{"a.b.c": "value"}``; values as their ``str``, cut to MLflow's limit."""
    flat: dict[str, str] = {}
    for key, value in values.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(flatten_params(value, f"{name}."))
            continue
        text = str(value)
        if len(text) > MAX_PARAM_LENGTH:
            marker = "...[truncated]"
            text = text[: MAX_PARAM_LENGTH - len(marker)] + marker
        flat[name] = text
    return flat


def git_revision(path: str | os.PathLike | None = None) -> str | None:
    """SHA of the checkout holding ``path`` (default: this package), ``-dirty`` if modified; else None."""
    where = Path(path) if path is not None else Path(__file__).resolve().parent
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=where, capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()
        status = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=where,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return f"{sha}-dirty" if status else sha


@contextlib.contextmanager
def tracked_run(
    experiment: str,
    *,
    run_name: str | None = None,
    params: Mapping[str, Any] | None = None,
    tags: Mapping[str, str] | None = None,
    tracking_uri: str | None = None,
) -> Iterator[mlflow.ActiveRun]:
    """Start an MLflow run in ``experiment``, log ``params`` (flattened) and tags, yield the active run.

    Tags always include ``git_sha`` (see :func:`git_revision`; "unknown" outside a checkout). Inside the
    block use ``mlflow.log_metric`` / ``mlflow.log_artifact``. The run ends FINISHED, or FAILED if the
    block raises.
    """
    uri = resolve_tracking_uri(tracking_uri)
    experiment_id = open_experiment(experiment, uri)
    mlflow.set_tracking_uri(uri)
    all_tags = {"git_sha": git_revision() or "unknown", **{k: str(v) for k, v in (tags or {}).items()}}
    with mlflow.start_run(experiment_id=experiment_id, run_name=run_name, tags=all_tags) as run:
        if params:
            mlflow.log_params(flatten_params(params))
        yield run
