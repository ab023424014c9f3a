"""Request bodies of the web interface; pydantic validates every one (unknown fields refused)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from pbrl.envs.tasks.navigation import ACTIONS

NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$"


class Body(BaseModel):
    model_config = ConfigDict(extra="forbid")


class DemoReset(Body):
    seed: int | None = Field(None, ge=0, le=2**31 - 1)


class DemoStep(Body):
    action: Literal[ACTIONS]  # type: ignore[valid-type]


class CompareStart(Body):
    group_size: int | None = Field(None, ge=1, le=10, description="M trajectories per group")
    num_queries: int | None = Field(None, ge=1, le=100, description="N answers at most")
    active: bool | None = None


class CompareAnswer(Body):
    query: int = Field(ge=0, description="index of the query on the page (0-based)")
    choice: Literal["left", "right", "cant_tell"]


class Instruction(Body):
    instruction: str = Field(max_length=2000)

    @field_validator("instruction")
    @classmethod
    def not_empty(cls, v: str) -> str:
        if not v.strip():
            raise ValueError("the instruction is empty: type what the robot should care about")
        return v.strip()


class Behaviour(Body):
    source: Literal["compare", "instruct", "demonstrate", "custom"]
    weights: list[float] | None = Field(None, max_length=16, description="only for source='custom'")
    episodes: int | None = Field(None, ge=1, le=8)


class SaveWeights(Body):
    source: Literal["compare", "instruct", "demonstrate"]
    name: str = Field(pattern=NAME_PATTERN)


class SaveSession(Body):
    name: str = Field(pattern=NAME_PATTERN)


class LoadSession(Body):
    path: str = Field(min_length=1, max_length=512, description="relative to the data folder")


def re_name(name: str) -> bool:
    """A plain name (what file names and method names in requests and configs must be)."""
    import re

    return re.match(NAME_PATTERN, name) is not None


class EvaluateStart(Body):
    scenario: str = Field(pattern=NAME_PATTERN, description="a key of pbrl/configs/scenarios/<task>.yaml")
    methods: list[str] | None = Field(None, min_length=2, max_length=12, description="default: all available now")
    questions: int | None = Field(None, ge=1, le=50)
    evaluator: str | None = Field(None, pattern=NAME_PATTERN)

    @field_validator("methods")
    @classmethod
    def plain_names(cls, v):
        if v is not None and not all(re_name(m) for m in v):
            raise ValueError("method names are plain names (letters, digits, _ and -)")
        return v


class EvaluateAnswer(Body):
    question: int = Field(ge=0, description="index of the question on the page (0-based)")
    option: int = Field(ge=0, le=11, description="position of the chosen behaviour (0 = A)")
