"""What every evdepth app does as a command-line process: run folders, one-line errors, SIGTERM.

- Run folders: ``${evdepth.run_suffix:}`` (registered on import) is a short random suffix, the same
  for the whole process, that the apps' ``hydra.run.dir`` / ``hydra.sweep.dir`` patterns append to the
  time: two runs started in the same second get two folders. :class:`OutputDirCheck` (a Hydra callback)
  creates the folder before Hydra does, so an unusable path is one clear line, not a traceback.
- Errors: :func:`cli_errors` prints a bad input (:class:`~evdepth.errors.EvdepthInputError`, or a required
  config key left at ``???``: OmegaConf's ``MissingMandatoryValue``), an unusable tracking store
  (:class:`~evdepth.errors.TrackingStoreError`), a full disk (:mod:`evdepth.disk_space`) or an expected fault
  of the run as one line ``<app>: <message>`` on stderr and exits non-zero (2 for bad input).
- SIGTERM: :func:`stop_on_sigterm` turns it into :class:`Terminated` at once (wherever the process is, e.g.
  waiting on a tracking server), so the job's MLflow run is closed as KILLED and the process exits with
  128 + 15 and a message; a second SIGTERM ends the process at once.
"""

from __future__ import annotations

import contextlib
import secrets
import signal
import sys
import threading
from collections.abc import Iterator, Mapping
from pathlib import Path
from types import FrameType
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import MissingMandatoryValue

from evdepth.disk_space import describe_disk_full, disk_full_error
from evdepth.errors import EvdepthInputError, TrackingStoreError

#: Exit status of a bad input (a config value, a file): the shell's "misuse" code.
INPUT_ERROR_STATUS = 2
#: Exit status of a job stopped by a full disk (one line naming the file and the free space).
DISK_FULL_STATUS = 1

# One value per process: every resolution of a run-dir pattern (Hydra resolves it more than once) agrees.
_RUN_SUFFIX = secrets.token_hex(3)
OmegaConf.register_new_resolver("evdepth.run_suffix", lambda: _RUN_SUFFIX, replace=True)


class Terminated(SystemExit):
    """The process received SIGTERM (``code`` = 128 + 15, the shell's convention for a signal)."""

    def __init__(self, signum: int) -> None:
        super().__init__(128 + signum)
        self.signum = signum

    def __str__(self) -> str:
        return f"stopped by {signal.Signals(self.signum).name}"


def _raise_terminated(signum: int, frame: FrameType | None) -> None:
    signal.signal(signum, signal.SIG_DFL)  # a second signal ends the process without clean-up
    raise Terminated(signum)


@contextlib.contextmanager
def stop_on_sigterm() -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`Terminated` in the main thread (module docstring); the
    previous handler is restored afterwards. Outside the main thread (no signals there) it does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def cli_errors(app: str, faults: Mapping[type[BaseException], int] | None = None) -> Iterator[None]:
    """Print what ends the app in an expected way as one line on stderr, and exit with its status.

    Args:
        app: the command name the lines start with.
        faults: further exception types reported this way, with their exit status (e.g. the training's
            non-finite values, 1).
    """
    faults = dict(faults or {})
    try:
        yield
    except Terminated as stop:
        print(f"{app}: {stop}; its MLflow run (if any) is marked KILLED", file=sys.stderr)
        raise
    except (EvdepthInputError, TrackingStoreError) as e:
        print(f"{app}: error: {e}", file=sys.stderr)
        sys.exit(INPUT_ERROR_STATUS)
    except MissingMandatoryValue as e:
        print(f"{app}: error: {missing_value_line(e)}", file=sys.stderr)
        sys.exit(INPUT_ERROR_STATUS)
    except tuple(faults) as e:
        print(f"{app}: {type(e).__name__}: {e}", file=sys.stderr)
        sys.exit(next(status for kind, status in faults.items() if isinstance(e, kind)))
    except Exception as e:
        full = disk_full_error(e)
        if full is None:
            raise
        print(f"{app}: error: {describe_disk_full(full)}", file=sys.stderr)
        sys.exit(DISK_FULL_STATUS)


def missing_value_line(error: MissingMandatoryValue) -> str:
    """``"dataset.root: a value is required (add dataset.root=<value> to the command)"``: the key a config
    left at ``???`` and the override that gives it."""
    key = error.full_key or "a key"
    return f"{key}: a value is required (add {key}=<value> to the command)"


class OutputDirCheck(Callback):
    """Create the run (or sweep) folder before Hydra writes into it; an unusable path (a file in the way,
    no permission) exits with one line naming the key and the path."""

    @staticmethod
    def _create(key: str, path: str) -> None:
        try:
            Path(path).mkdir(parents=True, exist_ok=True)
        except OSError as e:
            print(f"error: {key}: cannot create the output folder {path!r} ({e.strerror})", file=sys.stderr)
            sys.exit(INPUT_ERROR_STATUS)

    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        self._create("hydra.run.dir", str(config.hydra.run.dir))

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        self._create("hydra.sweep.dir", str(config.hydra.sweep.dir))
