"""Recorders: the only modules that import rerun and mcap (imported lazily by the runner).

``base`` defines the ``Recorder`` interface the runtime calls; ``rerun`` writes
``recording.rrd`` with a blueprint, ``mcap`` writes ``run.mcap`` with ROS 2 message types.
"""

from sbamp_twin.recording.base import MultiRecorder, NullRecorder, Recorder, StaticScene

__all__ = ["MultiRecorder", "NullRecorder", "Recorder", "StaticScene"]
