"""The reference values of Lukic et al. (`papers/lukic-cds-eye-arm-hand.md`), with sources.

The one place that spells the paper's numbers: the report sets them beside ours, the train and
validate stages compare the model's and the robot's lags with them. They are facts about the
paper, not parameters: the synthetic cohort's generator parameters (``params.yaml`` ``record:``)
were chosen from them, which is why matching them on the default cohort proves little.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PaperValue:
    """A value the paper reports: ``mean`` (and ``sd`` where given), its unit and its source."""

    mean: float
    sd: float | None
    unit: str
    source: str


LAG_FREE = PaperValue(
    46.69,
    14.73,
    "% of the arm's movement time",
    "section III.B: gaze reaches the target, no obstacle",
)
LAG_OBSTACLE = PaperValue(
    44.45, 9.55, "% of the arm's movement time", "section III.B: gaze reaches the target, obstacle"
)
LAG_TO_OBSTACLE = PaperValue(
    48.33,
    14.51,
    "% of the time to the hand's closest approach",
    "section III.B and Fig. 2(c): gaze reaches the obstacle",
)
DURATION_CV_FREE = PaperValue(
    13.62, None, "% of the mean movement time", "section III.B: sd of the time to complete motion"
)
DURATION_CV_OBSTACLE = PaperValue(
    12.35, None, "% of the mean movement time", "section III.B: sd of the time to complete motion"
)
D_SAFETY = PaperValue(0.142, 0.01, "m", "section V: safety distance of the human trials")
D_SAFETY_ROBOT_SCALE = PaperValue(
    0.5, None, "", "section V: the human d_safety rescaled by 2 for the child-sized iCub"
)


@dataclass(frozen=True)
class PaperAnova:
    """An F test the paper reports: F(df_effect, df_error) = F, with p where it gives one."""

    F: float
    df: tuple[int, int]
    p: float | None
    source: str


ANOVA_SUBJECT = PaperAnova(6.99, (2, 47), 0.0024, "section III.B: two-way ANOVA, subjects")
ANOVA_OBSTACLE = PaperAnova(0.58, (1, 47), None, "section III.B: two-way ANOVA, obstacle (n.s.)")

EFFORT_JOINTS: tuple[str, ...] = (
    "trunk_pitch",
    "trunk_yaw",
    "shoulder_abduction",
    "shoulder_flexion",
)
"""Section III.C / IV.B.3: the trunk and shoulder joints whose effort differs with the obstacle
(torso pitch and yaw, shoulder abduction-adduction and flexion-extension), which define the rest
posture (:data:`recording.vocabulary.REST_JOINTS` names the same joints)."""


# Kroemer et al., "Grasping with vision descriptors and motor primitives"
# (`papers/kroemer-ecvd-dmp-grasping.md`), section 3.2 and Fig. 6: 45 grasps in clutter per
# method, successes and failures by first collision, as a share of the trials. The text gives
# these numbers; the rest of Fig. 6 (the standard DMP's split of its failures) is only said to be
# "a majority" of object collisions, so it is not spelled here.
KROEMER_N_TRIALS = 45
KROEMER_SUCCESS = {
    "via_points": PaperValue(27.0, None, "% of trials", "section 3.2, Fig. 6: via points"),
    "dmp": PaperValue(7.0, None, "% of trials", "section 3.2, Fig. 6: standard DMP"),
    "ecvd_dmp": PaperValue(93.0, None, "% of trials", "section 3.2, Fig. 6: ECVD-DMP"),
}
KROEMER_FAILURES = {
    "via_points": {
        "obstacle_collision": PaperValue(
            73.0, None, "% of trials", "section 3.2: obstacle collisions in 73 % of the trials"
        ),
        "object_collision": PaperValue(
            0.0, None, "% of trials", "section 3.2: 'no collisions with the object'"
        ),
    },
    "ecvd_dmp": {
        "obstacle_collision": PaperValue(
            0.0, None, "% of trials", "section 3.2: 'no occurrences of collisions with obstacles'"
        ),
        "fell_while_closing": PaperValue(
            7.0,
            None,
            "% of trials",
            "section 3.2: the failures were the object falling down while the fingers were closing",
        ),
    },
}
KROEMER_DMP_MOSTLY = "object_collision"
"""Section 3.2: the standard DMP's failures were "a majority" collisions with the object."""
