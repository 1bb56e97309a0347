"""Recorded trajectories: states and gripper commands at the control rate, saved as .npz.

A demonstration is one :class:`Recording`: ``qpos`` (T, nq), ``qvel`` (T, nv) and the finger
command ``grip`` (T,) at each control step ``dt`` apart, plus a small JSON header (what scene it
was recorded in: environment, object variant, seed). Nothing else: a learner reading it sees
only what happened, not the script that made it happen.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from mjx_tamp.errors import ConfigError, MjxTampError

FORMAT = "mjx_tamp.recording/1"


@dataclasses.dataclass(frozen=True, eq=False)
class Recording:
    qpos: np.ndarray
    qvel: np.ndarray
    grip: np.ndarray
    dt: float
    header: dict

    def __post_init__(self):
        t = len(self.qpos)
        if self.qpos.ndim != 2 or self.qvel.ndim != 2 or len(self.qvel) != t or \
                np.shape(self.grip) != (t,):
            raise ConfigError(f"a recording needs qpos (T, nq), qvel (T, nv) and grip (T,), got "
                              f"{self.qpos.shape}, {self.qvel.shape}, {np.shape(self.grip)}")
        if not self.dt > 0:
            raise ConfigError(f"dt must be positive, got {self.dt}")

    def __len__(self) -> int:
        return len(self.qpos)

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        head = json.dumps({"format": FORMAT, "dt": self.dt, **self.header})
        with open(path, "wb") as f:
            np.savez_compressed(f, qpos=self.qpos, qvel=self.qvel, grip=self.grip,
                                header=np.array(head))
        return path

    @staticmethod
    def load(path: str | Path) -> Recording:
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                head = json.loads(str(z["header"]))
                qpos, qvel, grip = z["qpos"], z["qvel"], z["grip"]
        except (OSError, KeyError, ValueError) as exc:
            raise MjxTampError(f"{path} is not a readable recording: {exc}") from exc
        if head.pop("format", None) != FORMAT:
            raise MjxTampError(f"{path}: not a {FORMAT} file")
        dt = float(head.pop("dt"))
        return Recording(qpos, qvel, grip, dt, head)
