"""A study model for the engine tests (importable by Dask's worker processes, which the
tests' ``sys.path`` reaches): each sample returns ``y = 2 x``; the sample ``crash_at``, if
any, ends its worker process as a segfaulting solver would."""

import os
from dataclasses import dataclass


@dataclass(frozen=True)
class DoublingModel:
    """``evaluate`` returns {"y": 2 x}; at ``x == crash_at`` the process exits at once."""

    crash_at: int | None = None

    def definition(self):
        return {"kind": "doubling", "crash_at": self.crash_at}

    def setup(self):
        return {"factor": 2.0}

    def evaluate(self, context, inputs):
        if inputs["x"] == self.crash_at:
            os._exit(70)                # no exception, no cleanup: the worker is lost
        return {"y": context["factor"] * inputs["x"]}
