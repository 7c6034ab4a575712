"""Capture planning from the study's success maps (paper section 6).

Pure planning logic: parts and the emblem (:mod:`.parts`, :mod:`.emblem`), admissible scene
magnitudes from ``success.csv`` (:mod:`.admissible`), what each viewpoint inspects
(:mod:`.visibility`), choosing captures (:mod:`.search`), ordering them (:mod:`.ordering`),
the pipeline (:mod:`.planner`) and the report (:mod:`.report`). Robot geometry and the face-id
renderer come in as functions from the composition root; nothing here imports drivers or sim.
"""
