"""Where one update of the split low learner goes (issue 9): ``EpisodeReplay.sample_low`` against the SAC
step, Ant shapes (obs 29, act 8, batch 128, 2×256), interleaved, medians of 600 pairs.

    python bench/low_learner_profile.py
"""

import time

import numpy as np
import torch

from lesc_core.agent.factory import low_sac
from lesc_core.agent.replay import Episode, EpisodeReplay
from services.run.runio import build_config

torch.set_num_threads(1)
cfg = build_config(None, [], env="lesc/AntMaze-v0")
T, D, A = 500, 29, 8
rep = EpisodeReplay(200_000, T, D, A, seed=0)
rng = np.random.default_rng(0)
for _ in range(100):
    ep = Episode(obs=rng.normal(size=(T + 1, D)).astype(np.float32),
                 xy=rng.normal(size=(T + 1, 2)).astype(np.float32),
                 action=rng.uniform(-1, 1, (T, A)).astype(np.float32), reward=-np.ones(T, np.float32),
                 success=np.zeros(T, bool), hl_action=rng.normal(size=(T, 2)).astype(np.float32),
                 hl_t0=(np.arange(T) // 20 * 20).astype(np.int32), hl_source=np.zeros(T, np.uint8),
                 goal=np.zeros(2, np.float32), kind="train")
    rep.add(ep)
sac = low_sac(cfg, D, -np.ones(A, np.float32), np.ones(A, np.float32))
for _ in range(50):
    sac.update(rep.sample_low(128, rng))
ts, tu = [], []
for _ in range(600):
    t0 = time.perf_counter()
    b = rep.sample_low(128, rng)
    t1 = time.perf_counter()
    sac.update(b, stats=False)
    t2 = time.perf_counter()
    ts.append(t1 - t0)
    tu.append(t2 - t1)
print(f"sample_low {np.median(ts)*1e3:.3f} ms, SAC update {np.median(tu)*1e3:.3f} ms, "
      f"sampling share {np.median(ts)/(np.median(ts)+np.median(tu))*100:.1f} %")
