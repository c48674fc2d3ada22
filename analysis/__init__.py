"""Analysis of the human recordings (Lukic et al., section III.B) and the statistical report.

Notation (DESIGN.md): per clean trial, ``t`` (s) since the motion onset, ``s`` in [0, 1] the
normalised phase (onset to grasp), ``xi_e`` (px) the retinal error of the target (gaze minus
target), ``xi_a`` (m) the hand centre minus the target (table frame).

Modules: ``lag`` (gaze arrival at the target / obstacle as a percentage of the arm's movement
time / time to the closest approach), ``anova`` (two-way ANOVA subject x obstacle, Type II SS,
assumption checks, Tukey HSD), ``mixed_model`` (lag ~ condition + (1 | subject), REML) and
``bootstrap`` (two-stage cluster bootstrap of the lag per condition), ``effort`` (joint amplitudes
and the per-joint obstacle test with Holm correction), ``safety`` (minimum hand-obstacle
distance), ``truth`` (estimated against the synthetic generator's truth), ``robot_trials``
(outcomes of a robot campaign), ``figures``, ``figures_stats``, ``figures_models`` and
``figures_robot`` (plot functions that take an axis and data), ``report`` (the page: sections of
plain blocks, rendered as self-contained HTML and Markdown), ``report_inputs`` (every input of
the report, each optional) and ``report_sections`` (one module per section of the report).
"""
