"""bgr: blind dexterous grasping from joint encoders, composed with any arm, on any engine."""

__version__ = "0.1.0"
