"""robogonio: a robot-arm gonioreflectometer.

A six-axis robot carries a camera over a hemisphere around a flat sample lit by
an arc of point lights; the images give the sample's isotropic RGB BRDF,
delivered in the MERL binary format. Frames and units: docs/conventions.md; the
layers and the data flow: docs/architecture.md.
"""

__version__ = "0.1.0"
