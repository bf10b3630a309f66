"""The name a run's recordings carry (Rerun's recording name, the MCAP's metadata)."""

from __future__ import annotations

from sbamp_twin.recording.base import StaticScene


def recording_name(scene: StaticScene) -> str:
    """``<scenario> <arm> seed <seed>`` from the scene's metadata (else the track name)."""
    meta = scene.metadata
    parts = (meta.get("scenario", scene.track_name), meta.get("arm", ""))
    name = " ".join(p for p in parts if p)
    return f"{name} seed {meta['seed']}" if "seed" in meta else name


__all__ = ["recording_name"]
