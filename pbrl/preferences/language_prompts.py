"""Prompt templates for reward-weight prediction from language (Supp. B.3) and answer parsing.

The paper's template (``pbrl/configs/language/<task>.yaml``) is: task description, numbered
objective definitions, the question, the "spiked weights" request, optionally six in-context
examples (scenario, rationale, answer), then the user's instruction followed by "Rationale:" and
"Answer:". :meth:`PromptTemplate.render` builds the four variants of Table 3:

* ``plain``   – no examples; the model answers directly;
* ``icl``     – the six examples as scenario → answer (in-context learning);
* ``cot``     – no examples; the model first writes a rationale ("Let's think step by step",
  zero-shot chain of thought as in the paper's reference Kojima et al.);
* ``icl+cot`` – the paper's full template: examples with rationales, rationale then answer.

Answers list the weights in the prompt's objective order; :func:`parse_weight_answer` finds the
K-number list in a reply and :meth:`PromptTemplate.to_canonical` maps it to pbrl's order.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from pbrl.modules.simplex import project_to_simplex

VARIANTS = ("plain", "icl", "cot", "icl+cot")
CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs" / "language"
CANONICAL_ORDER = {
    "objectnav": ("time_efficiency", "path_efficiency", "house_exploration", "object_exploration", "safety"),
    "fleenav": ("time_efficiency", "house_exploration", "safety"),
}


class AnswerParseError(ValueError):
    """An LLM reply that contains no usable list of K weights."""


@dataclass(frozen=True)
class Example:
    scenario: str
    rationale: str
    answer: dict[str, float]


@dataclass(frozen=True)
class PromptTemplate:
    """One task's prompt content (see module docstring) and its objective orders."""

    task: str
    objectives: tuple[str, ...]  # pbrl's canonical sub_rewards order
    prompt_order: tuple[str, ...]  # order used in the prompt and in its answers
    names: dict[str, str]
    definitions: dict[str, str]
    task_description: str
    question: str
    spiked: str
    answer_format: str
    example_label: str
    examples: tuple[Example, ...]
    test_instructions: tuple[tuple[str | None, str], ...] = ()

    @property
    def num_objectives(self) -> int:
        return len(self.objectives)

    # ---- ordering ----------------------------------------------------------------------------
    def to_canonical(self, prompt_ordered) -> np.ndarray:
        v = dict(zip(self.prompt_order, np.asarray(prompt_ordered, dtype=np.float64)))
        return np.array([v[o] for o in self.objectives])

    def to_prompt_order(self, canonical) -> np.ndarray:
        v = dict(zip(self.objectives, np.asarray(canonical, dtype=np.float64)))
        return np.array([v[o] for o in self.prompt_order])

    def example_weights(self) -> np.ndarray:
        """The examples' answers, (E, K), in canonical order."""
        return np.array([[ex.answer[o] for o in self.objectives] for ex in self.examples])

    # ---- rendering ---------------------------------------------------------------------------
    @staticmethod
    def _fmt(values) -> str:
        return "[" + ",".join(f"{x:g}" for x in values) + "]"

    def render(self, variant: str, instruction: str) -> str:
        """The prompt text for ``variant`` ∈ VARIANTS and the user's ``instruction``."""
        if variant not in VARIANTS:
            raise ValueError(f"unknown prompt variant {variant!r}; choose one of {VARIANTS}")
        if not isinstance(instruction, str) or not instruction.strip():
            raise ValueError("the language instruction is empty")
        icl, cot = variant in ("icl", "icl+cot"), variant in ("cot", "icl+cot")
        names = ", ".join(self.names[o] for o in self.prompt_order)
        lines = [self.task_description, "", "Objectives are:"]
        lines += [f"{i}. {self.names[o]}: {self.definitions[o]}" for i, o in enumerate(self.prompt_order, 1)]
        lines += ["", self.question.format(names=names), self.spiked, self.answer_format]
        if cot:
            lines.append('First explain your rationale, then give the answer on a line starting with "Answer:".')
        else:
            lines.append('Give only the answer, on a line starting with "Answer:".')
        if icl:
            lines += ["", "Here are some examples."]
            for i, ex in enumerate(self.examples, 1):
                lines.append(f"{i}. {self.example_label}: {ex.scenario}")
                if cot:
                    lines.append(f"   Rationale: {ex.rationale}")
                lines.append(f"   Answer: {self._fmt(ex.answer[o] for o in self.prompt_order)}")
        lines += ["", f"{self.example_label}: {instruction.strip()}"]
        if cot:
            lines.append("Rationale:" if icl else "Rationale: Let's think step by step.")
        lines.append("Answer:")
        return "\n".join(lines)


def load_prompt_template(task: str = "objectnav", path: str | Path | None = None) -> PromptTemplate:
    """Read ``pbrl/configs/language/<task>.yaml`` (or ``path``) into a :class:`PromptTemplate`."""
    p = Path(path) if path is not None else CONFIG_DIR / f"{task}.yaml"
    if not p.is_file():
        raise FileNotFoundError(f"no language prompt template for task {task!r} at {p}")
    cfg = yaml.safe_load(p.read_text())
    task = cfg["task"]
    objs = cfg["objectives"]
    canonical = CANONICAL_ORDER.get(task, tuple(objs))
    prompt_order = tuple(cfg["prompt_order"])
    if sorted(prompt_order) != sorted(canonical) or sorted(objs) != sorted(canonical):
        raise ValueError(f"{p}: prompt_order / objectives must be a permutation of {canonical}")
    examples = []
    for ex in cfg.get("examples", []):
        if sorted(ex["answer"]) != sorted(canonical):
            raise ValueError(f"{p}: example answer keys {sorted(ex['answer'])} do not match the objectives")
        examples.append(Example(ex["scenario"], ex["rationale"], {k: float(v) for k, v in ex["answer"].items()}))
    tests = tuple((t.get("scenario"), t["text"]) for t in cfg.get("test_instructions") or [])
    return PromptTemplate(
        task=task,
        objectives=tuple(canonical),
        prompt_order=prompt_order,
        names={k: v["name"] for k, v in objs.items()},
        definitions={k: v["definition"] for k, v in objs.items()},
        task_description=cfg["task_description"].strip(),
        question=cfg["question"].strip(),
        spiked=cfg["spiked"].strip(),
        answer_format=cfg["answer_format"].strip(),
        example_label=cfg.get("example_label", "Instruction"),
        examples=tuple(examples),
        test_instructions=tests,
    )


_NUMBER = r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?"
_LIST = re.compile(r"[\[(]([^\[\]()]*)[\])]")


def _numbers(text: str) -> list[float]:
    return [float(x) for x in re.findall(_NUMBER, text)]


def parse_weight_answer(text: str, num_objectives: int) -> np.ndarray:
    """The K weights in an LLM reply, normalised onto Δ_K (in the order the reply lists them).

    Looks after the last "Answer:" first (else in the whole reply) for the last bracketed list of
    exactly K numbers, then for exactly K bare numbers. Non-negative answers are divided by their
    sum (so percentages work); others are Euclidean-projected onto Δ_K. Raises
    :class:`AnswerParseError` (a ValueError) naming what was found when nothing fits.
    """
    if not isinstance(text, str) or not text.strip():
        raise AnswerParseError("the LLM answer is empty")
    k = num_objectives
    idx = text.lower().rfind("answer:")
    regions = [text[idx + len("answer:") :], text] if idx >= 0 else [text]
    found_sizes = []
    for region in regions:
        lists = [_numbers(m.group(1)) for m in _LIST.finditer(region)]
        found_sizes += [len(x) for x in lists if x]
        good = [x for x in lists if len(x) == k]
        if good:
            values = np.array(good[-1])
            break
        bare = _numbers(region)
        if region is regions[0] and len(bare) == k:
            values = np.array(bare)
            break
    else:
        sizes = sorted(set(found_sizes))
        raise AnswerParseError(
            f"no list of K={k} weights found in the LLM answer"
            + (f" (found lists of {sizes} numbers)" if sizes else "")
            + f": {text.strip()[:200]!r}"
        )
    if not np.all(np.isfinite(values)):
        raise AnswerParseError(f"the LLM answer's weights are not finite: {values.tolist()}")
    if np.all(values >= 0) and values.sum() > 0:
        return values / values.sum()
    return project_to_simplex(values)
