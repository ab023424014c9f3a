"""A minimal client for any OpenAI-compatible chat-completions endpoint (standard library only).

POST ``{base_url}/chat/completions`` with ``{"model", "messages", "temperature"}`` and read
``choices[0].message.content``. Configuration comes from the arguments or, failing those, the
environment: ``OPENAI_BASE_URL`` (default ``https://api.openai.com/v1``), ``OPENAI_MODEL``
(default ``gpt-3.5-turbo``, the ChatGPT model family the paper used) and ``OPENAI_API_KEY``
(optional: local servers usually need none). The key is sent only in the Authorization header;
it is never logged, never part of an error message or ``repr``.

Transient failures (connection refused, time-outs, HTTP 429 and 5xx) are retried with
exponential back-off; then, as for other HTTP errors and malformed replies, a
:class:`ChatCompletionsError` (a RuntimeError) names the endpoint and the problem.
"""

from __future__ import annotations

import json
import os
import time
import urllib.error
import urllib.request

DEFAULT_BASE_URL = "https://api.openai.com/v1"
DEFAULT_MODEL = "gpt-3.5-turbo"


class ChatCompletionsError(RuntimeError):
    """The endpoint could not be reached or did not answer with a chat completion."""


class ChatCompletionsBackend:
    """Sends a prompt as one user message and returns the reply text."""

    def __init__(
        self,
        base_url: str | None = None,
        model: str | None = None,
        api_key: str | None = None,
        *,
        temperature: float = 0.0,
        timeout: float = 60.0,
        max_retries: int = 3,
        backoff: float = 0.5,
        system_prompt: str | None = None,
    ):
        self.base_url = (base_url or os.environ.get("OPENAI_BASE_URL") or DEFAULT_BASE_URL).rstrip("/")
        self.model = model or os.environ.get("OPENAI_MODEL") or DEFAULT_MODEL
        self._api_key = api_key if api_key is not None else os.environ.get("OPENAI_API_KEY")
        self.temperature = temperature
        self.timeout = timeout
        self.max_retries = max_retries
        self.backoff = backoff
        self.system_prompt = system_prompt

    def __repr__(self) -> str:
        key = "set" if self._api_key else "none"
        return f"ChatCompletionsBackend(base_url={self.base_url!r}, model={self.model!r}, api_key=<{key}>)"

    @property
    def url(self) -> str:
        return f"{self.base_url}/chat/completions"

    def complete(self, prompt: str) -> str:
        """The model's reply to ``prompt`` (retrying transient failures)."""
        messages = [{"role": "system", "content": self.system_prompt}] if self.system_prompt else []
        messages.append({"role": "user", "content": prompt})
        body = json.dumps({"model": self.model, "messages": messages, "temperature": self.temperature}).encode()
        headers = {"Content-Type": "application/json"}
        if self._api_key:
            headers["Authorization"] = f"Bearer {self._api_key}"
        last = "no attempt made"
        for attempt in range(self.max_retries + 1):
            if attempt:
                time.sleep(self.backoff * 2 ** (attempt - 1))
            req = urllib.request.Request(self.url, data=body, headers=headers, method="POST")
            try:
                with urllib.request.urlopen(req, timeout=self.timeout) as resp:
                    raw = resp.read()
            except urllib.error.HTTPError as e:
                detail = self._redact(e.read()[:300].decode("utf-8", "replace"))
                last = f"HTTP {e.code} {e.reason}: {detail}"
                if e.code == 429 or e.code >= 500:
                    continue
                raise ChatCompletionsError(
                    f"chat-completions endpoint {self.url} refused the request: {last}"
                ) from None
            except (urllib.error.URLError, TimeoutError, ConnectionError) as e:
                reason = getattr(e, "reason", e)
                last = self._redact(f"{type(e).__name__}: {reason}")
                continue
            return self._content(raw)
        raise ChatCompletionsError(
            f"could not reach chat-completions endpoint {self.url} after {self.max_retries + 1} attempts ({last})"
        )

    def _redact(self, text: str) -> str:
        """Remove the API key from text that is about to go into an error message."""
        return text.replace(self._api_key, "<redacted>") if self._api_key else text

    def _content(self, raw: bytes) -> str:
        try:
            reply = json.loads(raw)
            content = reply["choices"][0]["message"]["content"]
        except (ValueError, KeyError, IndexError, TypeError):
            raise ChatCompletionsError(
                f"chat-completions endpoint {self.url} sent a reply without "
                f"choices[0].message.content: {self._redact(repr(raw[:200]))}"
            ) from None
        if not isinstance(content, str):
            raise ChatCompletionsError(f"chat-completions endpoint {self.url} sent non-text content")
        return content
