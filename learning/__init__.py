"""The learning procedure of the train stage: demonstrations from the clean tables, SEDS model
selection, the CDS and the rest-posture model, and their evaluation against the humans.

Built on :mod:`models` (the estimators, which know nothing of the pipeline) and
:mod:`analysis.lag` (the one lag definition); the stage ``train`` only reads, calls
:func:`learning.procedure.learn` and writes.
"""
