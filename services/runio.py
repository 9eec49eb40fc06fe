"""Run directories: the resolved config, ``metrics.jsonl``, and atomic checkpoints (SPEC §5.15).

Checkpoints are ``checkpoints/ckpt-<env_steps>/{model.safetensors,state.json}``, written to a
temporary directory and moved into place with ``os.replace``; the last two are kept and
``checkpoints/latest`` names the newest. Tensors go through safetensors, counters through JSON;
nothing is pickled.
"""

from __future__ import annotations

import json
import os
import shutil
import threading
import time
from pathlib import Path
from typing import Any

import torch
import yaml
from safetensors.torch import load_file, save_file

from lesc_core.config import ConfigError, RunConfig, resolve_config


def load_config_file(path: Path | None) -> dict[str, Any]:
    """A JSON, YAML or TOML file as a dict (empty for None); unreadable files raise ConfigError."""
    if path is None:
        return {}
    try:
        text = Path(path).read_text()
        if path.suffix == ".json":
            data = json.loads(text)
        elif path.suffix == ".toml":
            import tomllib

            data = tomllib.loads(text)
        else:
            data = yaml.safe_load(text)
    except (OSError, ValueError, yaml.YAMLError) as exc:
        raise ConfigError(f"cannot read config file {path}: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"config file {path} must hold a mapping")
    data.pop("config_hash", None)  # written beside a resolved config; derived, not an input
    return data


def build_config(config_file: Path | None, overrides: list[str] | None, **top: Any) -> RunConfig:
    return resolve_config(load_config_file(config_file), overrides, **top)


def write_config(run_dir: Path, cfg: RunConfig) -> None:
    run_dir.mkdir(parents=True, exist_ok=True)
    data = cfg.model_dump(mode="json")
    data["config_hash"] = cfg.config_hash()
    atomic_write_text(run_dir / "config.yaml", yaml.safe_dump(data, sort_keys=False))


def read_run_config(run_dir: Path) -> RunConfig:
    data = yaml.safe_load((Path(run_dir) / "config.yaml").read_text())
    data.pop("config_hash", None)
    return RunConfig.model_validate(data)


def atomic_write_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)


class MetricsWriter:
    """Appends one flat JSON object per line; every record gets ``time`` and a default ``role``."""

    def __init__(self, path: Path, role: str = "learner", ident: str = "0") -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._f = path.open("a", buffering=1)
        self._lock = threading.Lock()
        self.role, self.ident = role, ident
        self.last: dict[str, dict[str, Any]] = {}

    def __call__(self, record: dict[str, Any]) -> None:
        rec = {"time": time.time(), "role": self.role, "id": self.ident, **record}
        with self._lock:
            self._f.write(json.dumps(rec, default=float) + "\n")
        self.last[str(rec.get("event") or rec["role"])] = rec

    def close(self) -> None:
        self._f.close()


def read_metrics(path: Path) -> list[dict[str, Any]]:
    out = []
    for line in Path(path).read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue  # a torn last line of a killed process
    return out


def save_checkpoint(run_dir: Path, tensors: dict[str, torch.Tensor], state: dict[str, Any], keep: int = 2) -> Path:
    """Write ``ckpt-<env_steps>`` atomically, update ``latest``, keep the newest ``keep``."""
    root = Path(run_dir) / "checkpoints"
    root.mkdir(parents=True, exist_ok=True)
    name = f"ckpt-{int(state['env_steps']):09d}"
    tmp = root / f".{name}.tmp{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    save_file({k: v.contiguous() for k, v in tensors.items()}, str(tmp / "model.safetensors"))
    (tmp / "state.json").write_text(json.dumps(state, default=int))
    final = root / name
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    atomic_write_text(root / "latest", name + "\n")
    ckpts = sorted(p for p in root.glob("ckpt-*") if p.is_dir())
    for old in ckpts[:-keep]:
        shutil.rmtree(old, ignore_errors=True)
    return final


def find_checkpoint(run_dir: Path, which: str = "latest") -> Path:
    """``latest`` (via the pointer) or an explicit checkpoint directory."""
    if which != "latest":
        p = Path(which)
        if not (p / "state.json").exists():
            raise FileNotFoundError(f"no checkpoint at {p}")
        return p
    root = Path(run_dir) / "checkpoints"
    pointer = root / "latest"
    if not pointer.exists():
        raise FileNotFoundError(f"no checkpoint in {root}")
    return root / pointer.read_text().strip()


def load_checkpoint(path: Path) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    return load_file(str(Path(path) / "model.safetensors")), json.loads((Path(path) / "state.json").read_text())
