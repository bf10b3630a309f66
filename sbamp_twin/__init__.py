"""sbamp-twin: a MuJoCo digital twin of an F1/10 car running SBAMP."""

__version__ = "0.1.0"
