"""Logs where users look (issue 35): every role logs to stderr as well as to ``logs/<role>-<id>.log`` (with a
level on each line), so ``docker-compose logs -f learner`` shows the run; the learner's metrics records that
mark progress become one line each (events, evaluations, update statistics at most every 10 s)."""

from __future__ import annotations

import logging
import os
import subprocess
import sys
from pathlib import Path

from services.run.runio import MetricsWriter, progress_line

ROOT = Path(__file__).resolve().parents[1]
SNIPPET = ("import sys; from pathlib import Path; from services.run.processes import setup_logging; "
           "setup_logging(Path(sys.argv[1]), 'learner', '0').info('phase train at 4000 env steps')")


def _run(run_dir: Path, **env: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", SNIPPET, str(run_dir)], cwd=ROOT, capture_output=True, text=True,
                          timeout=120, env={**os.environ, **env})


def test_a_role_logs_to_stderr_and_to_its_file(tmp_path: Path) -> None:
    proc = _run(tmp_path / "a")
    assert proc.returncode == 0, proc.stderr
    line = "learner-0 INFO lesc.learner: phase train at 4000 env steps"
    assert line in proc.stderr
    assert line in (tmp_path / "a" / "logs" / "learner-0.log").read_text()
    quiet = _run(tmp_path / "b", LESC_LOG_STDERR="0")  # what lesc train sets: it keeps logs/<role>.out already
    assert quiet.returncode == 0 and line not in quiet.stderr
    assert line in (tmp_path / "b" / "logs" / "learner-0.log").read_text()


def test_progress_lines() -> None:
    assert progress_line({"role": "learner", "event": "phi_commit", "env_steps": 150000, "phi_version": 3}) == \
        "phi_commit at 150,000 env steps (phi_version 3)"
    assert progress_line({"role": "evaluator", "eval": "report", "env_steps": 25000, "eval_success_rate": 0.5}) == \
        "eval report: success 0.50 at 25,000 env steps"
    assert progress_line({"role": "learner", "env_steps": 9000, "updates": 12345, "low_loss": 1.0}) == \
        "train at 9,000 env steps, 12,345 updates"
    assert progress_line({"role": "actor", "env_steps": 9000, "return": -500.0}) is None  # episodes: too many
    assert progress_line({"role": "learner", "event": "alive_put", "process": "actor/0"}) is None


def test_metrics_writer_logs_progress_throttled(tmp_path: Path) -> None:
    records: list[logging.LogRecord] = []

    class Keep(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            records.append(record)

    log = logging.getLogger("lesc.test_role_logs")
    log.addHandler(Keep())
    log.setLevel(logging.INFO)
    w = MetricsWriter(tmp_path / "metrics.jsonl", tensorboard=False, log=log, log_every_s=3600)
    for i in range(5):
        w({"role": "learner", "env_steps": 1000 * i, "updates": 10 * i})  # update statistics: the first only
    w({"role": "learner", "event": "alarm", "counter": "nonfinite_bundle_actor", "env_steps": 5000})
    w({"role": "evaluator", "eval": "validation", "env_steps": 5000, "validation_success_rate": 1.0})
    w.close()
    assert [r.getMessage() for r in records] == [
        "train at 0 env steps, 0 updates",
        "alarm at 5,000 env steps (counter nonfinite_bundle_actor)",
        "eval validation: success 1.00 at 5,000 env steps"]
    assert records[1].levelno == logging.WARNING
    assert len((tmp_path / "metrics.jsonl").read_text().splitlines()) == 7


def test_a_failing_role_exits_even_when_its_error_report_cannot_be_written() -> None:
    """issue 35: on a full disk the learner logged "fatal error; exiting" and then stayed alive: writing the
    traceback raised (ENOSPC), so os._exit was never reached while Zenoh's threads kept the process up. Here a
    non-daemon thread plays Zenoh's part and stderr is /dev/full, where every write fails with ENOSPC."""
    code = ("import threading, time; from services.run.processes import exit_on_error\n"
            "threading.Thread(target=time.sleep, args=(600,)).start()\n"
            "def boom(): raise OSError(28, 'No space left on device')\n"
            "exit_on_error('learner', boom)\n")
    with open("/dev/full", "w") as full:
        proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=full,
                              timeout=120)
    assert proc.returncode == 1
