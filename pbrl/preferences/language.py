"""Reward weights from a language instruction (paper Sec. 3.3, "Language Instructions").

The instruction is put into the paper's prompt template (Supp. B.3, variant plain / ICL / CoT /
ICL+CoT, :mod:`pbrl.preferences.language_prompts`), sent to a backend, and the K numbers in the
reply become the weights (normalised, projected onto Δ_K, mapped from the prompt's objective
order to pbrl's). Backends:

* :class:`pbrl.preferences.chat_completions.ChatCompletionsBackend` – any OpenAI-compatible
  chat-completions endpoint (the paper used ChatGPT);
* :class:`pbrl.preferences.embedding_backend.EmbeddingBackend` – offline, no server.

A reply without a usable K-number list is asked for again (``max_attempts``); if none parses,
an :class:`AnswerParseError` (ValueError) names what was found.
"""

from __future__ import annotations

from typing import Protocol

from pbrl.preferences.estimate import WeightEstimate
from pbrl.preferences.language_prompts import (
    VARIANTS,
    AnswerParseError,
    PromptTemplate,
    load_prompt_template,
    parse_weight_answer,
)


class TextBackend(Protocol):
    def complete(self, prompt: str) -> str: ...


class LanguageLearner:
    """``fit(instruction) -> WeightEstimate`` through an LLM (or the offline embedding backend)."""

    def __init__(
        self,
        backend,
        *,
        task: str = "objectnav",
        template: PromptTemplate | None = None,
        variant: str = "cot",
        max_attempts: int = 3,
    ):
        if variant not in VARIANTS:
            raise ValueError(f"unknown prompt variant {variant!r}; choose one of {VARIANTS}")
        if max_attempts < 1:
            raise ValueError("max_attempts must be ≥ 1")
        self.backend = backend
        self.template = template if template is not None else load_prompt_template(task)
        self.variant = variant
        self.max_attempts = max_attempts

    def prompt(self, instruction: str) -> str:
        """The exact prompt text sent for ``instruction``."""
        return self.template.render(self.variant, instruction)

    def _reply(self, instruction: str) -> str:
        if hasattr(self.backend, "answer"):
            return self.backend.answer(self.template, self.variant, instruction)
        return self.backend.complete(self.prompt(instruction))

    def fit(self, instruction: str) -> WeightEstimate:
        if not isinstance(instruction, str) or not instruction.strip():
            raise ValueError("the language instruction is empty")
        k = self.template.num_objectives
        replies, last_error = [], None
        for _ in range(self.max_attempts):
            reply = self._reply(instruction)
            replies.append(reply)
            try:
                prompt_ordered = parse_weight_answer(reply, k)
            except AnswerParseError as e:
                last_error = e
                continue
            w = self.template.to_canonical(prompt_ordered)
            return WeightEstimate(
                weights=w / w.sum(),
                method=f"language:{self.variant}",
                objectives=self.template.objectives,
                num_queries=1,
                info={"reply": reply, "attempts": len(replies), "prompt_order_weights": prompt_ordered},
            )
        raise AnswerParseError(
            f"no reply of {self.max_attempts} attempt(s) had a list of K={k} weights; last problem: {last_error}"
        )


__all__ = ["LanguageLearner", "AnswerParseError", "TextBackend"]
