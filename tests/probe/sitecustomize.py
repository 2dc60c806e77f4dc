"""Test probe, loaded by every Python process whose PYTHONPATH starts with this folder.

With ``DROPPERLIFE_PROBE_DIR`` set, the stages of a member (:func:`models.assessment.run_member`:
catenary, droppers, fatigue) each leave a file ``<stage>.<pid>`` in that folder when they start,
and the stage named in the file ``STAGE`` of that folder (else by ``DROPPERLIFE_PROBE_STAGE``)
then sleeps ``DROPPERLIFE_PROBE_HOLD_S`` seconds, so that a test can kill processes while a
member is in that stage. The sleep changes no result. Nothing is patched without the variable.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import os
import sys
import time
from pathlib import Path
from typing import Any

_DIR = os.environ.get("DROPPERLIFE_PROBE_DIR")
_TARGET = "models.assessment"
_STAGES = {"simulate": "catenary", "simulate_line": "droppers", "assess_history": "fatigue"}
_state = {"fatigue_seen": False}


def _mark(stage: str) -> None:
    assert _DIR is not None
    Path(_DIR, f"{stage}.{os.getpid()}").write_text(str(time.time()))
    held = Path(_DIR, "STAGE")  # a test may change the held stage while the server runs
    if (held.read_text().strip() if held.exists() else os.environ.get("DROPPERLIFE_PROBE_STAGE")) == stage:
        time.sleep(float(os.environ.get("DROPPERLIFE_PROBE_HOLD_S", "5")))


def _wrap(fn: Any, stage: str) -> Any:
    def probe(*args: Any, **kwargs: Any) -> Any:
        if stage != "fatigue" or not _state["fatigue_seen"]:
            _state["fatigue_seen"] = stage == "fatigue"
            _mark(stage)
        return fn(*args, **kwargs)

    return probe


class _Patch(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Patches models.assessment right after it is executed, before anyone imports its names."""

    def find_spec(self, name: str, path: Any, target: Any = None) -> Any:
        if name != _TARGET:
            return None
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        if spec is None or spec.loader is None:
            return None
        self._loader = spec.loader
        spec.loader = self
        return spec

    def create_module(self, spec: Any) -> Any:
        return self._loader.create_module(spec)

    def exec_module(self, module: Any) -> None:
        self._loader.exec_module(module)  # type: ignore[attr-defined]
        for name, stage in _STAGES.items():
            setattr(module, name, _wrap(getattr(module, name), stage))
        original = module.run_member

        def run_member(*args: Any, **kwargs: Any) -> Any:
            _state["fatigue_seen"] = False  # the fatigue probe fires once per member
            return original(*args, **kwargs)

        run_member.__module__, run_member.__qualname__ = _TARGET, "run_member"  # pickled by name
        module.run_member = run_member


if _DIR:
    sys.meta_path.insert(0, _Patch())
