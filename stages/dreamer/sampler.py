"""What a dreamer training step draws: pairs of panoramas from different train houses, and seed
episodes (with a texture source from another house) for the instruction-consistency loss."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from schemas.errors import DataError
from schemas.layout import Dataset
from schemas.r2r import load_r2r
from stages.dreamer.data import load_house, load_panos
from stages.dreamer.losses import Trajectory


class PanoSampler:
    """Pairs of panoramas from different train houses, and seed episodes for L_ins."""

    def __init__(self, root: Path, resolution: tuple[int, int], episodes: bool = False, tokenizer=None,
                 max_tokens: int | None = None, classes: bool = False):
        """``classes``: every panorama comes with its class map as a fourth channel (a class-aware dreamer)."""
        self.root = root
        self.classes = classes
        self.size = tuple(resolution)
        self.ds = Dataset(root)
        self.scans = self.ds.houses(["train"])
        if len(self.scans) < 2:
            raise DataError(self.ds.houses_dir, "-", "split", f"the dreamer needs 2 or more train houses, found {len(self.scans)}")
        self.houses = {s: load_house(root, s, with_rooms=False) for s in self.scans}
        self.viewpoints = {s: h.viewpoints for s, h in self.houses.items()}
        self.episodes = []
        if episodes:
            path = self.ds.source_r2r_path
            train = set(self.scans)
            # One entry per instruction, so that every instruction is equally likely.
            episodes = [(i, ep) for i, ep in enumerate(load_r2r(path)) if ep.scan in train]
            known = {s: set(h.positions) for s, h in self.houses.items()}
            for i, ep in episodes:  # now, not hours into training when a step first draws it
                unknown = [k for k, vp in enumerate(ep.path) if vp not in known[ep.scan]]
                if unknown:
                    raise DataError(path, i, f"path[{unknown[0]}]",
                                    f"viewpoint {ep.path[unknown[0]]!r} is not in {ep.scan}'s connectivity")
            self.episodes = [(ep, text) for _, ep in episodes for text in ep.instructions]
            if not self.episodes:
                raise DataError(path, "-", "scan", "no seed episode lies in a train house (L_ins needs some)")
        self.tokenizer = tokenizer
        self.max_tokens = max_tokens

    def load(self, scan: str, vps: list[str], device) -> torch.Tensor:
        return load_panos(self.ds, scan, vps, self.size, device, self.classes)

    def _other_house(self, rng: np.random.Generator, a: int) -> int:
        b = int(rng.integers(len(self.scans) - 1))
        return b + (b >= a)

    def pairs(self, rng: np.random.Generator, n: int, device) -> tuple[torch.Tensor, torch.Tensor, list]:
        picks = []
        for _ in range(n):
            a = int(rng.integers(len(self.scans)))
            b = self._other_house(rng, a)
            sa, sb = self.scans[a], self.scans[b]
            picks.append((sa, self.viewpoints[sa][rng.integers(len(self.viewpoints[sa]))],
                          sb, self.viewpoints[sb][rng.integers(len(self.viewpoints[sb]))]))
        a = torch.cat([self.load(sa, [va], device) for sa, va, _, _ in picks])
        b = torch.cat([self.load(sb, [vb], device) for _, _, sb, vb in picks])
        return a, b, picks

    def trajectories(self, rng: np.random.Generator, n: int, device) -> list[Trajectory]:
        from stages.speaker.data import trajectory_inputs

        out = []
        for _ in range(n):
            ep, text = self.episodes[rng.integers(len(self.episodes))]
            b = self.scans[self._other_house(rng, self.scans.index(ep.scan))]
            vb = self.viewpoints[b][rng.integers(len(self.viewpoints[b]))]
            view_ix, angles = trajectory_inputs(self.houses[ep.scan].positions, ep.path, ep.heading)
            tokens = self.tokenizer.encode(text, self.max_tokens)
            out.append(Trajectory(
                panos=self.load(ep.scan, list(ep.path), device),
                view_index=torch.from_numpy(view_ix).to(device),
                angle_feats=torch.from_numpy(angles).to(device),
                tokens=torch.tensor(tokens, dtype=torch.long, device=device),
                texture_source=self.load(b, [vb], device),
            ))
        return out
