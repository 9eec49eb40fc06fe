"""The numbers a revision produces, as hashes: run at two revisions, equal hashes mean a refactor changed no number.

    .venv/bin/python -m bench.fingerprint                         # this tree
    git worktree add ../old REV && cp bench/fingerprint.py ../old/bench/ \
        && PYTHONPATH=../old .venv/bin/python -m bench.fingerprint   # the same at REV (its code first on the path)

Three tiny serial runs (the tests' fast schedule, seed 3): Point Maze and Ant Maze U with ``lesc``, Point Maze with
``flat-sac``. For each: the sha256 of every tensor of the final checkpoint (weights, optimiser states, RNG states)
and of the metrics fingerprint ``tests/test_trainer.py`` compares (every episode's steps, returns and decisions).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import tempfile
from pathlib import Path

from safetensors.numpy import load_file

from services.run.runio import read_metrics
from tests.test_trainer import fingerprint, make_cfg, train

RUNS = (("lesc/PointMaze-v0", "lesc", 600), ("lesc/AntMaze-v0", "lesc", 600), ("lesc/PointMaze-v0", "flat-sac", 400))


def run_hashes(root: Path) -> dict[str, dict[str, str]]:
    out = {}
    for env, preset, steps in RUNS:
        d = root / f"{env.split('/')[1]}-{preset}"
        train(d, make_cfg(env=env, preset=preset, steps=steps, seed=3), save_buffer=True)
        h = hashlib.sha256()
        for f in sorted((d / "checkpoints").rglob("*.safetensors")):
            for k, v in sorted(load_file(f).items()):
                h.update(k.encode())
                h.update(v.tobytes())
        metrics = json.dumps(fingerprint(read_metrics(d / "metrics.jsonl")), default=str).encode()
        out[f"{env}:{preset}"] = {"weights_sha256": h.hexdigest(),
                                  "metrics_sha256": hashlib.sha256(metrics).hexdigest()}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=None, help="also write the hashes as JSON here")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="lesc-fingerprint-") as tmp:
        hashes = run_hashes(Path(tmp))
    print(json.dumps(hashes, indent=1))
    if args.out:
        args.out.write_text(json.dumps(hashes, indent=1) + "\n")


if __name__ == "__main__":
    main()
