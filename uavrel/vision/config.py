"""Settings of the rendered front end (owned by the vision work; extended there)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class RenderedConfig(BaseModel):
    """Rendered-image ORB front end settings."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    scene_size_m: float = Field(1500.0, gt=0.0)
