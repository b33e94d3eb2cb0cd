"""The workflows: the instrument's steps composed from the core, the rig and the acquisition.

``calibration`` (the calibration steps from sessions), ``lab_images`` (calibration from a
lab's own images), ``reduce`` (sessions to BRDF samples), ``score`` (a twin's results against
its truth) and ``demo`` (the whole chain on the simulated rig). The numerical core never
imports them.
"""
