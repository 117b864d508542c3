"""How the speaker writes: one config for the caption stage and the speaker's held-out metrics."""
from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class Decoding(BaseModel):
    model_config = ConfigDict(extra="forbid")

    method: Literal["greedy", "sample", "beam"] = Field("greedy", description="greedy, sample (temperature, nucleus) or beam.")
    temperature: float = Field(1.0, gt=0, description="Softmax temperature when sampling (below 1: fewer odd words).")
    top_p: float = Field(0.9, gt=0, le=1, description="Nucleus sampling: draw from the most likely words holding this share (1: all).")
    beam: int = Field(4, ge=1, description="Beam width when method is beam.")
    length_penalty: float = Field(1.0, ge=0, description="Beam: rank by log-probability / length**this (1: mean per word, 0: sum).")
    no_repeat_ngram: int = Field(3, ge=0, description="No n-gram of this length occurs twice in an instruction (0: off).")

    def kwargs(self) -> dict:
        """The arguments of ``Speaker.generate``."""
        return self.model_dump()
