"""Service settings, from environment variables prefixed ``DROPPERLIFE_`` (pydantic-settings)."""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict


def cgroup_cpu_limit(root: Path = Path("/sys/fs/cgroup")) -> float | None:
    """CPUs the cgroup's quota allows: cgroup v2 ``cpu.max`` ("quota period" or "max"), else
    cgroup v1 ``cpu/cpu.cfs_quota_us`` over ``cpu.cfs_period_us`` (-1: no quota); None without one."""
    try:
        quota, period = (root / "cpu.max").read_text().split()[:2]
        return None if quota == "max" else int(quota) / int(period)
    except (OSError, ValueError):
        pass
    for v1 in (root / "cpu", root / "cpu,cpuacct"):
        try:
            quota_us = int((v1 / "cpu.cfs_quota_us").read_text())
            period_us = int((v1 / "cpu.cfs_period_us").read_text())
        except (OSError, ValueError):
            continue
        return None if quota_us <= 0 or period_us <= 0 else quota_us / period_us
    return None


def _usable_cpus() -> int:
    """CPUs this process may use: the affinity mask and, in a container, the cgroup CPU quota
    (v2 or v1), rounded down, at least 1."""
    n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    limit = cgroup_cpu_limit()
    if limit is not None:
        n = min(n, max(1, int(limit)))
    return max(1, n)


ENV_PREFIX = "DROPPERLIFE_"
"""The prefix of every setting's environment variable."""


class Settings(BaseSettings):
    """Embedded defaults need no setup: a local process pool and SQLite under ``data_dir``."""

    # an error never shows the value it refuses: a key list's secrets would reach the log
    model_config = SettingsConfigDict(env_prefix=ENV_PREFIX, env_file=None, extra="ignore", hide_input_in_errors=True)

    data_dir: Path = Field(Path("data"), description="Job database and result files")
    host: str = Field("127.0.0.1", description="Address the server listens on")
    port: int = Field(8000, ge=1, le=65535)
    workers: int = Field(default_factory=lambda: _usable_cpus(), ge=1, le=64)
    """Worker processes that run jobs."""
    member_processes: int = Field(
        default_factory=lambda: _usable_cpus(),
        ge=1,
        le=64,
        description="Processes a job runs its ensemble members on (without DROPPERLIFE_DASK_SCHEDULER)",
    )
    max_members: int = Field(64, ge=2, le=256, description="Largest ensemble (members per train type)")
    max_member_runs: int = Field(512, ge=2, description="Largest number of simulated passages of one job")
    max_queue: int = Field(100, ge=1, description="Queued jobs beyond which submissions get 429")
    max_request_bytes: int = Field(16 * 1024 * 1024, ge=1024, description="Largest request body")
    job_timeout_s: float = Field(3600.0, gt=0, description="A job running longer fails")
    api_keys: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description="When set, every POST and DELETE needs one: name=secret entries (or bare secrets, named "
        "key- and the first 8 hex digits of their SHA-256), "
        "comma-separated or a JSON list; a job can be cancelled or purged only with the key that submitted it",
    )
    admin_keys: Annotated[list[str], NoDecode] = Field(
        default_factory=list, description="Keys (same form) that may also cancel and purge every job"
    )
    protect_reads: bool = Field(False, description="Reads need a key too (with API keys set)")
    dask_scheduler: str | None = Field(None, description="Dask scheduler address for assessments and studies")
    dask_timeout_s: float = Field(
        10.0,
        gt=0,
        description="How long a job waits for the Dask scheduler to answer and for a worker to be connected to it "
        "(at the start, and while the cluster has none); past it the job fails",
    )
    max_spans: int = Field(60, ge=1)
    max_droppers: int = Field(2000, ge=1)
    max_elements: int = Field(
        100_000, ge=1, description="Most finite elements of one catenary model (spans x span / element length)"
    )
    max_simulated_s: float = Field(120.0, gt=0, description="Longest simulated passage")
    max_time_steps: int = Field(400_000, ge=1)
    max_history_samples: int = Field(5_000_000, ge=1, description="Longest load history for /v1/fatigue")
    log_level: Literal["debug", "info", "warning", "error"] = Field("info", description="Least level logged")

    @field_validator("api_keys", "admin_keys", mode="before")
    @classmethod
    def _split_keys(cls, value: Any) -> Any:
        if isinstance(value, str):
            text = value.strip()
            if value and text in ("", "[]"):  # e.g. "${A}" or "[${A}]" unset: it must not leave the service open
                raise ValueError("is set but holds no key; unset it (or set it empty) for no keys")
            if text.startswith("{"):
                raise ValueError("give name=secret entries, comma-separated, or a JSON list of them, not an object")
            if text.startswith("["):
                import json

                try:
                    return json.loads(text)
                except json.JSONDecodeError as exc:  # without the text: it holds the secrets
                    raise ValueError(f"not a JSON list of keys (position {exc.pos}: {exc.msg})") from None
            keys = [k.strip() for k in text.split(",") if k.strip()]
            if text and not keys:  # e.g. "${A},${B}" with both unset: it must not leave the service open
                raise ValueError("is set but holds no key (only commas or spaces); unset it for no keys")
            return keys
        return value

    @model_validator(mode="after")
    def _distinct_key_names(self) -> Settings:
        """Key names own jobs: two keys of one name would share them (and one would be the admin's)."""
        from .security import digest_like_names, empty_secret_names, named_keys

        names = [n for n, _ in named_keys(self.api_keys, "key")] + [n for n, _ in named_keys(self.admin_keys, "admin")]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise ValueError(f"API key names must be distinct (they own jobs): {', '.join(map(repr, twice))} twice")
        taken = digest_like_names(self.api_keys) + digest_like_names(self.admin_keys)
        if taken:
            raise ValueError(
                f"API key names of the form of a bare secret's (key- or admin- and 8 hex digits): "
                f"{', '.join(map(repr, taken))}; give another name"
            )
        empty = empty_secret_names(self.api_keys) + empty_secret_names(self.admin_keys)
        if empty:
            raise ValueError(f"API keys without a secret: {', '.join(map(repr, empty))} (give name=secret)")
        secrets = [s for _, s in named_keys(self.api_keys, "key") + named_keys(self.admin_keys, "admin")]
        if any(not s for s in secrets):
            raise ValueError("an API key is empty")
        if len(set(secrets)) < len(secrets):  # the first would always match: the other's rights lost
            raise ValueError("two API keys have the same secret")
        return self


@lru_cache
def get_settings() -> Settings:
    return Settings()
