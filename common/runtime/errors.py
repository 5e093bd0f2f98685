"""Errors of the runtime: pipeline files and launches."""

from __future__ import annotations

from stereonav.common.errors import StereonavError, UsageError

__all__ = ["LaunchError", "PipelineError"]


class PipelineError(UsageError):
    """A pipeline description that cannot be used: the message names the file and the key
    (``robot.toml: services.camera.flags.fps: must be a string, number, boolean or list``)."""


class LaunchError(StereonavError, RuntimeError):
    """A pipeline that did not come up: the router's port stayed closed, a service exited
    before it was ready or was not alive in time (exit 1)."""
