# Where the recordings come from. `raw` is the folder of MCAP recordings (docs/recording-format.md)
# that the pipeline reads; `generate` names the synthetic cohorts that the `record` stage writes
# into it (from the params section given). For your own recordings: `raw: path/to/them` and
# `generate: {}`; DVC then tracks that folder instead of running `record`.
source:
  raw: data/raw
  generate: {synthetic: record}

# Synthetic human cohort (sim.human, stage `record`). Defaults follow section III of Lukic et al.
# Units: SI, radians; positions in the table frame (x right, y away from the subject, z up).
record:
  seed: 20240607
  n_subjects: 3
  n_trials: 8
  conditions: [free, obstacle]
  handedness: right
  randomise_order: true
  # master-clock time line; movement time lognormal with the paper's CV per condition
  timing:
    pre_cue_s: [0.5, 1.0]
    reaction_time_s: [0.2, 0.4]
    movement_time:                    # per condition: mean (s) and the paper's CV
      free: {mean_s: 1.15, cv: 0.1362}
      obstacle: {mean_s: 1.35, cv: 0.1235}
    subject_speed_sd: 0.0
    grasp_delay_s: [0.06, 0.14]
    post_grasp_s: 0.5
    grasp_event_drop_fraction: 0.0    # trials whose `grasped` event is lost
  # hand transport speed profile: minimum_jerk | beta (skewed bell u^(a-1) (1-u)^(b-1)) |
  # lognormal (sigma-lognormal cut at two distance quantiles; stops against the target)
  reach:
    profile: minimum_jerk
    beta_shape: [2.0, 3.0]
    lognormal_sigma: 0.4
    lognormal_quantiles: [1.0e-4, 0.98]
  # table markers (m); safety distance 0.142 +- 0.01 m; head-camera pose for the gaze image
  scene:
    hand_start: [0.0, 0.0, 0.03]
    target: [0.05, 0.32, 0.08]
    obstacle: [0.13, 0.14, 0.09]
    placement_sd_m: 0.004
    d_safety_mean_m: 0.142
    d_safety_sd_m: 0.01
    via_elevation_deg: 30.0
    camera:
      width: 640
      height: 480
      fx: 520.0
      fy: 520.0
      cx: 320.0
      cy: 240.0
      position: [0.04, -0.3, 0.5]
      look_at: [0.03, 0.16, 0.0]
  # gaze landing lags (fraction of movement time): subject effect via subject_lag_means,
  # obstacle effect via obstacle_lag_effect (0 = none, as in the paper)
  gaze:
    lag_mean: 0.4557
    subject_lag_means: [0.375, 0.456, 0.537]
    subject_lag_sd: 0.08
    lag_sd_free: 0.13
    lag_sd_obstacle: 0.085
    obstacle_lag_effect: 0.0
    lag_bounds: [0.12, 0.9]
    obstacle_fixation:
      lag_offset: 0.0276
      lag_sd: 0.13
      lag_correlation: 0.8
      lag_bounds: [0.12, 0.9]         # a negative low end: gaze on the obstacle before onset
    fixation_radius_px: 25.0
    saccades: {base_s: 0.025, per_deg_s: 0.0022}
    min_dwell_s: 0.08
    blinks: {rate: 0.8, max: 3, duration_s: [0.1, 0.3], margin_s: 0.15}
  # arm model (m), the rest posture of its IK (rad, order of IMU_JOINTS) and the IK
  arm:
    trunk_base: [-0.12, -0.25, -0.2]
    shoulder_offset: [0.18, 0.0, 0.52]
    upper_arm_m: 0.3
    forearm_m: 0.26
    hand_offset: [0.0, 0.015, -0.08]
    posture:
      start: [0.0, 0.02, 0.0, -0.15, 0.16, 0.28, 1.7, 0.2, 0.0, 0.15]
      goal_free: [0.0, 0.12, 0.04, 0.6, 0.1, 0.12, 0.7, 0.3, 0.0, 0.03]
      goal_obstacle: [0.0, 0.0, 0.04, 1.3, 0.1, 0.12, 0.85, 0.3, 0.0, 0.03]
      via_obstacle: [0.0, 0.25, 0.15, 0.2, 0.4, 0.0, 0.3, 0.0, 0.0, 0.0]
      trial_sd: 0.1
    ik:
      joint_weights: [6.0, 3.0, 3.0, 1.0, 1.0, 1.5, 1.0, 2.0, 3.0, 3.0]
      damping: 0.001
      null_gain: 0.8
      max_iter: 200
      tol_m: 1.0e-06
  # preshape postures (rad, order of HAND_DOF) and glove calibration spread
  hand:
    rest: [0.3, 0.3, 0.3, 0.4, 0.4, 0.45, 0.45, 0.5, 0.1]
    open: [0.8, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.1, 0.35]
    grasp: [0.9, 0.5, 0.4, 0.7, 0.6, 0.75, 0.6, 0.9, 0.15]
    peak_fraction: [0.6, 0.8]
    peak_scale_sd: 0.08
    glove_gain_sd: 0.08
    glove_crosstalk_sd: 15.0
    glove_offset_range: [300.0, 1200.0]
  # t_device = t_master * (1 + drift) + offset; sync pulse k at master_t0_s + k * sync.period_s
  clocks:
    master_t0_s: 0.0
    offset_range_s: [0.02, 0.35]
    drift_sd: 3.0e-05
    sample_jitter_s: 0.0003
    sync:                             # the sync box and the faults of its line
      period_s: 1.0
      jitter_s: 0.0001
      faults:
        late_fraction: 0.0            # per (pulse, device): stamped late by late_s
        late_s: [0.01, 0.02]
        missing_fraction: 0.0         # per (pulse, device): stamp lost
        unsynced_fraction: 0.0        # per (trial, device): no pulses at all
  # nominal device rates (Hz)
  rates:
    gaze: 25.0
    imu: 25.0
    glove: 25.0
    stereo: 100.0
  # white-noise sd per field, spikes (k sd), dropped / duplicated sample fractions
  sensors:
    gaze_px: 3.0
    object_px: 1.0
    imu_rad: 0.008
    glove_counts: 5.0
    stereo_hand_m: 0.003
    stereo_object_m: 0.002
    spike_fraction: 0.005
    spike_sigma: [6.0, 12.0]
    drop_fraction: 0.01
    duplicate_fraction: 0.005

# Eye-arm lag, ANOVA, joint effort, safety distance (stage `analyze`); the lag definitions are
# also those the train and validate stages measure models and the robot by
analysis:
  lag:                          # the lag definition; the train stage measures the models' lags by it
    fixation_threshold_px: 25.0 # gaze on an object: retinal error under this (px)
    min_dwell_s: 0.08           # ...for at least this long (s)
    arm_method: tail            # tail | speed | grasp (arm arrival at the target)
    arm_tail_fraction: 0.4      # tail fit over the last 40% of the hand-target distance
    arm_speed_fraction: 0.05    # threshold of the 'speed' method, fraction of peak speed
    arm_tail_orders: [3, 4]     # leading powers of the tail fit: 3 minimum-jerk end, 4 flatter
    arm_order_margin: 0.0       # another power than the first must fit 1 + this times better
    onset_method: clean         # clean (preprocess onset) | fit
    gaze_crossing: midpoint     # linear | midpoint (linear enters ~17 ms late: saccades < 40 ms)
    # trials (trials.parquet t_arrival_s, fitted by the preprocessing to the raw hand samples,
    # end shape chosen per subject) | samples (tail fit to the clean samples: their smoothing
    # rounds a stop against the target, +225 ms on a faulty lognormal cohort, 7.8 pp). With
    # trials the default cohort's movement-time bias is 0 ms (samples +23), but the clean
    # gaze's ~+12 ms entry shows: lag error 1.5 pp (samples 0.5)
    arm_arrival_from: trials
    # tracker (gaze.parquet: the eye tracker's own samples) | grid (the clean samples, whose
    # spline through a saccade shorter than a sample period crosses the threshold late:
    # +12 ms on the default cohort, 0.9 ms between the tracker's samples)
    gaze_from: tracker
  convergence:                  # the convergence lag of model rollouts and robot trials
    fraction: 0.05              # a state has arrived at this fraction of its start norm
  stats:
    alpha: 0.05                 # ANOVA decisions, Holm-corrected effort tests, Tukey
    effort_test: welch          # welch | mannwhitney | anova (subject-blocked)
    ci_level: 0.95              # mixed-model Wald and cluster-bootstrap intervals
    n_boot: 2000                # cluster-bootstrap replicates (subjects, then their trials)
    bootstrap_seed: 0           # seed of the bootstrap's numpy Generator

# The statistical report (stage `report`)
report:
  profile_points: 101           # s grid of the Fig. 2 profiles
  field_grid_points: 30         # per axis, the grid of the learned-field streamlines
  rollout_demos: 3              # demos per group (held out, training) whose CDS rollout is drawn
  rollout_duration_factor: 1.5  # rollouts run for this many times the demo's duration
  success_ci_level: 0.95        # Wilson intervals of the robot success rates
  max_listed_failures: 20       # failed robot trials listed per experiment

# Cleaning, synchronisation, segmentation and resampling (stage `preprocess`)
preprocess:
  grid_hz: 25.0
  rerun_trials: 2
  margins_s: [1.0, 0.3]         # margins.parquet: before the onset, after the grasp (s)
  outliers:
    window_s: {gaze: 0.28, imu: 0.28, glove: 0.28, stereo: 0.09}
    threshold: 3.5
    prepass_threshold: 3.0
    bandwidth_s: {gaze: 0.04, imu: 0.02, glove: 0.012, stereo: 0.012}
    min_scale: {gaze: 0.05, imu: 0.0001, glove: 0.5, stereo: 5.0e-05}
    n_passes: 6
    method: {gaze: median, imu: quadratic, glove: quadratic, stereo: spline}
  gaps: {gap_factor: 1.5, max_gap_s: {gaze: 0.4, imu: 0.2, glove: 0.2, stereo: 0.1}, margin_s: 0.1}
  smoothing: {window_s: {gaze: 0.0, imu: 0.09, glove: 0.09, stereo: 0.035}}
  spline: {degree: 3, smoothing: {gaze: 1.0, imu: 1.0, glove: 1.0, stereo: 1.0}}
  clocks: {pulse_t0_s: 0.0, pulse_period_s: 1.0, min_pulses: 1, min_stamps: 2, outlier_ms: 5.0,
           max_drift_ppm: 1000.0, late_only: true, max_residual_ms: 5.0,
           motion_fallback: false, reference: stereo,
           xcorr_rate_hz: 500.0, xcorr_max_lag_s: 1.5, xcorr_onset_fraction: 0.2}
  segmentation: {onset_speed_mps: 0.05, min_motion_s: 0.1, fit_fractions: [0.2, 0.5],
                 at_target_m: 0.03, closed_fraction: 0.9, speed_rate_hz: 500.0,
                 refine_onset: true,
                 # the start shapes (speed ~ (t - t_onset)^(a-1)) compared per subject over all
                 # their trials (residual in noise variances; 3 = minimum jerk, kept unless another
                 # fits better by shape_margin a trial), by fits to shape_fraction of the way
                 # (2 vs 3 differ by 0.5-5 a trial on beta reaches, by 8-16 on others; the
                 # lognormal vs 3 by 1.5-6 on lognormal reaches, 3-9 on others); and a
                 # sigma-lognormal speed (Plamondon; null: not a candidate), which never starts
                 # from rest: its onset is the time it has covered lognormal_onset_quantile of its
                 # way (1e-4: 0.03 mm of a 0.3 m reach, below any tracker; the rig's truth too), its sd
                 # pooled per condition, fitted to shape_fraction of the way
                 reach_fit: {pre_s: 0.3, max_rms_m: 0.01, max_misfit: 1.15, onset_fraction: 0.7,
                             start_shapes: [2.0, 3.0], shape_margin: 0.5,
                             lognormal_onset_quantile: 1.0e-4, shape_fraction: 0.9},
                 grasp_fit_orders: [3],
                 # arm arrival from the raw hand samples, from 60 % of the distance left to 0.3 s
                 # after the grasp: a smooth end (power 3) or a stop at a finite speed (power 1),
                 # chosen per subject by a chi-square test (stop fit with a 4th term) at this level
                 arrival_fit: {fraction: 0.6, orders: [3, 1], terms: [3, 3], after_s: 0.3,
                               stop_alpha: 0.01}}
  glove: {dead_sd_counts: 1.0, saturated_fraction: 0.5, max_condition: 1000.0}

# SEDS, CDS (eye -> arm -> hand), rest posture P(q | x), model selection (stage `train`).
# The lags of the models are measured with `analysis.lag`.
train:
  seds: {tol: 1.0e-9, stability_margin: 0.01, max_samples: 2000}   # options not searched
  cds: {coupling_ea_components: 4, coupling_ah_components: 4, alpha_a: 1.0, alpha_h: 1.0,
        beta_a: 1.0, beta_h: 1.0, eye_tol: null, arm_tol: null, hand_tol: null, rel_tol: 0.001,
        anchor_couplings: true, reg_covar: 1.0e-6,
        # human timing (models/cds.py): the eye fixates, then saccades (gated: a phase gate that
        # opens at the demos' mean saccade onset; seds: the paper's first-order eye, which leaves
        # at once); Psi_e sees the eye's phase and ignores fixation error under the dead zone
        # (fraction of the mean start error); the arm's speed profile and overall speed from the
        # demos (without the calibration a cohort with later saccades gets its arm late: lag 54 %
        # against the humans' 60 %; with it 63 %)
        eye_model: gated, coupling_deadzone: 0.1, coupling_phase_gain: 1.0,
        calibrate_speed: true, speed_profile: [arm]}
  rest_posture: {n_components: 4, frame: target}   # x = palm - target (m, table axes)
  selection:                    # per DS (eye, arm, hand): the grid point of least held-out RMSE
    n_folds: 5                  # over trials; 10 doubles the stage for no change of the chosen K
    grid: {n_components: [2, 4, 6], objective: [mse, likelihood], max_iter: [300]}
  rollout_factor: 30.0
  cds_conditions: [free]
  rest_conditions: [free, obstacle]
  seed: 0

# PyBullet validation of the learned CDS on the simulated iCub (stage `validate`).
# World frame: m, x forward, y left, z up, origin on the ground under the pelvis.
validate:
  methods: [cds]                # add cds_no_avoidance for the ablation without obstacle handling
  scenarios: [free, obstacle, target_perturbed, obstacle_perturbed]
  n_trials: 20                  # per scenario (and method)
  seed: 0                       # trial seeds: seed .. seed + n_trials - 1
  rerun_trials: 1               # representative trials per scenario in the .rrd
  rerun_every: 2                # log every 2nd control step
  d_safety: null                # m, via-point distance; null: the human d_safety of the analysis
  d_safety_scale: 0.5           # ... times this (child-sized iCub, section V)
  trial:
    workspace_lo: [0.20, -0.13, 0.62]    # target cube low corner (centres); side below
    workspace_size: 0.15
    timeout_s: 15.0
    obstacle_lateral: [0.09, 0.11]       # m beside the start palm along the reach
    obstacle_offset: [0.045, 0.065]      # m in front of the predicted palm path
    obstacle_to_target: 0.14
    max_obstacle_depth: 0.02
    jump_progress: [0.3, 0.7]            # target_perturbed: jumps at this fraction of the way
    jump_distance: [0.04, 0.08]          # m
    # obstacle_perturbed: at this time (s after the start, the hand moving; not a fraction of the
    # distance covered, which a posterior detour keeps near 0 until the turn to the target) the
    # obstacle jumps onto the palm-to-grasp segment (then), at a seeded fraction of it and offset
    # beside it (m, + = away from the body, where the open fingers sweep), redrawn until it
    # stands this far from the robot, from the target axis and from its old place (m; none in
    # max_layout_draws: tried again at the next control step); no model is consulted
    obstacle_jump_time: [0.08, 0.16]  # before the ablation meets the old place (0.18-0.30 s)
    obstacle_jump_fraction: [0.45, 0.65]
    obstacle_jump_side_offset: [0.0, 0.04]
    obstacle_jump_clearance: 0.04
    # the robot's grasp posture (world.grasp_posture: its own kinematics, no learned model) keeps
    # this far (m) from the jumped obstacle: at 0.10 m from the target axis alone a jump still
    # landed inside the grasp posture's forearm (seed 0 trial 5: -34 mm) or 2.5 mm from the back
    # of its hand (12), a grasp no plan can make; 0.04 (the clearance from the robot now) left
    # 5 of 40 trials with no admissible place; 0.02 keeps the hand's guard (8 mm) and the arm's
    # clearance task (3 cm) from deciding the grasp pose
    obstacle_jump_grasp_clearance: 0.02
    # from the target axis (m): the target's and the obstacle's radii and 4 cm between them; the
    # back of the hand at the grasp pose is the grasp posture's check above (it was 0.10 m here)
    obstacle_jump_to_target: 0.08
    obstacle_jump_min: 0.03
    # no admissible draw of the rule (a palm-to-grasp segment too short to keep the distances
    # above, or the old place where the rule puts it): redrawn with the offset on either side
    # and the fraction clamped to obstacle_jump_to_target from the target, then with the offset
    # up to this (m) on either side (at 0.06, seed 0 trial 9, a 15 cm reach, found none while
    # its hand moved: an error, not a perturbed trial)
    obstacle_jump_redraw_offset: 0.10
    max_layout_draws: 200
    # obstacle_layout segment (the default; a rule that consults no model): the obstacle on the
    # start-to-grasp segment at a seeded fraction of it, displaced perpendicular by a seeded
    # offset (m, + = away from the body), the target uniform in the workspace cube with no
    # redraw; predicted_path: the issue-7 layouts above, beside the model's predicted path.
    # What made it pass (seeds 0 / 1000, cds): the jump at a seeded time (obstacle_perturbed
    # 14 / 13 of 20 before the rest); the arm's clearance task in the IK (forearm touches of the
    # lift and hold, the elbow end on the obstacle's top rim); the hand guard from the perceived
    # obstacle (world.ik.guard_*: hand touches after plans below hand_clearance, 12 of 20 plans of
    # seed 0 keep less: the posterior side is the only open one); the jump kept off the robot's
    # grasp posture (obstacle_jump_grasp_clearance) and its redraws; unclear mid-reach re-plans
    # refined part by part (controller). Seeds 0 / 1000 / 2000 (20 each): obstacle 19 / 18 / 19,
    # obstacle_perturbed 20 / 20 / 20, zero obstacle collisions (failures: 2 drops, 2 knocks)
    obstacle_fraction: [0.4, 0.6]
    obstacle_side_offset: [-0.03, 0.03]
    obstacle_layout: segment
    world:
      physics_hz: 240.0
      control_substeps: 4
      solver_iterations: 20    # each costs ~17 us per 34 motor rows plus the contacts; 10 saves
                               # ~22 % of the physics but drops grasps (60-85 % success per scenario)
      robot_base_xyz: [0.0, 0.0, 0.64]
      table_center_xy: [0.33, -0.05]
      table_size: [0.4, 0.7, 0.04]
      table_height: 0.58
      table_friction: 0.6
      # a target higher than the table stands on a column (and the obstacle on another), not on
      # a raised table: a table raised to the highest targets' base meets the forearm (7 of 20
      # free trials dragged on it, stick-slip knocks); "table" raises the table instead
      support: stands
      stand_length: 0.2
      target:                   # wine glass (m, kg)
        radius: 0.02
        height: 0.18
        mass: 0.05
        lateral_friction: 1.2
        spinning_friction: 0.002
        rolling_friction: 0.0
        rgba: [0.8, 0.1, 0.1, 1.0]
      obstacle:                 # champagne glass
        radius: 0.02
        height: 0.2
        mass: 0.1
        lateral_friction: 1.2
        spinning_friction: 0.002
        rolling_friction: 0.0
        rgba: [0.9, 0.8, 0.2, 1.0]
      finger_friction: 1.5
      torso_force: 60.0         # motor forces (N) and torques (N m)
      arm_force: 30.0
      hand_force: 0.04          # N m, iCub-like and weak (sim.robot.world: the grasp is sensitive)
      thumb_force: 0.06
      head_force: 10.0
      arm_position_gain: 0.3
      hand_position_gain: 0.2
      hand_max_velocity: 2.0
      # start posture (rad): torso pitch, roll, yaw, then the 7 right-arm joints
      home_q: [0.069, -0.224, 0.027, -0.049, 1.007, -0.576, 1.426, -0.772, 0.436, 0.25]
      home_gaze: [-0.2, 0.0, -0.35, 0.0]   # eyes_tilt, eye pan, neck_pitch, neck_yaw (rad)
      approach_yaw: 1.5707963267948966     # rad: palm facing the body midline, fingers forward
      grasp_height: 0.045       # m, palm centre above the target centre
      grasp_gap: 0.003          # m, palm to cylinder surface
      ik: {gain: 0.5, orientation_gain: 0.5, orientation_weight: 0.3, damping: 0.02,
           null_gain: 0.05, max_dq: 0.05, max_lead: 0.25, avoid_clearance: 0.03,
           avoid_gain: 1.0,       # m, 1/step: the arm off the obstacle (controller.arm_clearance)
           guard_clearance: 0.008, guard_gain: 0.5, guard_weight: 10.0}  # the hand off it
      camera: {width: 320, height: 240, focal_px: 257.0, eye_weight: 1.0, neck_weight: 0.3,
               damping: 1.0}
      cache_dir: null           # folder of the rewritten URDF; null: the system temp folder
      collision_model: primitive  # primitive (capsules, boxes, hulls) | vhacd | shipped (peer)
      visuals: false            # load the visual meshes (only rendered images need them)
      clearance_range: 0.1      # m, robot-obstacle distances resolved at every physics step
      contact_erp: 0.8          # contact error reduction per physics step
    controller:
      arm_frame: reach          # reach | table
      eye_gain: -2.0            # robot px -> model px
      arm_scale: null           # robot m per model m; null: per trial, from the start distance
      hand:                     # hand attractors of the reach: closures of the 9 motors
        open: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.4]
        contact: [0.0, 0.0, 0.0, 0.1, 0.1, 0.1, 0.1, 0.1, 0.0]
        obstacle: [0.0, 0.0, 0.0, 0.9, 0.9, 0.9, 0.9, 0.9, 0.0]
        max_opening: 1.5
        obstacle_max_opening: 0.0
      grasp_tol: 0.015          # m, end of Algorithm 1
      settle_s: 0.5
      approach: {tol: 0.004, s: 1.0, speed: 0.04, still_speed: 0.01}   # m, s, m/s: last millimetres
      closing:
        fingers: [0.0, 0.0, 0.0, 0.9, 0.9, 0.9, 0.9, 0.9, 0.0]
        fingers_s: 0.5
        grasp: [0.9, 0.6, 0.9, 0.9, 0.9, 0.9, 0.9, 0.9, 0.0]
        thumb_s: 0.6
      lift: {height_m: 0.12, speed: 0.15}   # m, m/s (success needs criteria.lift_height)
      # human rest joints -> iCub: offset + sign * q
      rest_posture: {use: true, sign: [1.0, 1.0, 1.0, -1.0], offset: [0.0, 0.0, 0.35, 0.0]}
      gaze_at_obstacle: true
      # the gaze leaves the obstacle for the target once the camera has held it within the
      # humans' fixation threshold (25 model px) for their shortest fixation (0.08 s, both from
      # analysis.lag); dwell_s null holds it until segment 2 (obstacle lag 60 +- 3 %, seed 0)
      obstacle_glance: {dwell_s: 0.08, fixation_px: 25.0}
      # 1/s; the gaze servo's error follows the torso's motion at rate / gain: at 5 the retinal
      # error stayed at 30-36 model px (the lag's threshold is 25) while the torso moved, and the
      # free lag (gated eye) was 58 +- 18 %; at 30 it is 44 +- 5 % (seed 0, humans 45.5 +- 12.5)
      gaze_feedback: 30.0
      # object positions from the eye camera: frame rate, detection delay, detector field (px)
      perception: {camera_hz: 30.0, delay_frames: 1, field_px: [560.0, 480.0]}
      arm_clearance: always     # off | grasp | always: the IK keeps the arm off the obstacle
      planning:                 # section IV.B.3, with the hand's extent (sim.robot.via_planning)
        margin: 0.03            # m, the forearm's half-width in the forearm-slice check
        margin_z: 0.03          # m, above the cylinder top
        coronal_x: 0.05         # m, x of the body's coronal plane (forearm slice)
        forearm_drop: 0.13      # m, the forearm's lowest point below the palm (elbow end)
        directions: [posterior, superior, anterior]
        horizon_s: 8.0
        dt: 0.04                # s, forward-model sample step
        replan_tol: 0.01        # m, an object moved more than this -> re-plan
        via_tol: 0.02           # m, via-point reached
        hand_clearance: 0.015   # m, planned gap between the hand's shapes and the obstacle
        target_clearance: 0.01  # m, ... and between the flexed or opening hand and the target
        target_approach: 0.04   # m, ... and the open hand, until the palm is this close to the goal
        via_step: 0.015         # m, via-point candidates: distances this far apart...
        via_steps: 8            # ... this many per shift ...
        via_shifts: [0.0, 0.02, 0.04, 0.06, 0.08]   # ... shifted this far (m) along the reach
        # re-plans in mid-reach: one side, pre-shape, every 2nd candidate; when none of them is
        # clear, the other parts (grid offsets, the flexed hand, the other sides), one per
        # control period, until one is (sim.robot.controller: the refinement)
        replan_stride: 2
        transition_s: 0.6       # s, the fingers change closure within this time
        enabled: true           # obstacle handling (method cds_no_avoidance switches it off)
        forward_model: lookup   # lookup (tabulated, real time) | euler | multirate (peers)
        eye_grid_px: 480.0      # model px, half side of the lookup's start eye-state grid
        eye_grid_n: 33          # nodes per side
    criteria:                   # success: grasped, lifted and held by friction alone
      lift_height: 0.1
      hold_time: 1.0
      lift_detect: 0.02
      knock_distance: 0.05
      knock_tilt: 0.5
      closed_closure: 0.6        # mean closure of the 8 finger motors: the hand closed (the
                                # flexed obstacle configuration, 0.56, is not)
      contact_memory: 0.1
      max_penetration: 0.005    # m, deeper hand-target penetration is the penetration failure

# The DMPs of Kroemer et al. from the clean cohort (stage `train_dmp`): hand transport and
# finger opening on one canonical system, imitated by locally weighted regression
train_dmp:
  demos:
    conditions: [free]          # demonstrations without an obstacle (the paper's were free)
    approach_fraction: 0.25     # the approach direction: the last 25 % of the hand's path
    finger_motors: [3, 4, 5, 6, 7]   # index, middle, ring-little: their mean closure
  primitives:
    n_weights_per_dim: 30
    alpha_z: 25.0               # beta_z = alpha_z / 4 (critically damped)
    phase_end: 0.01             # x(tau)
    regression: lwr
    min_amplitude: 0.001        # m (or opening): smaller training amplitudes are not scaled
    n_fingers: 3
    eta: 0.25                   # the ECVD-DMP's supervisory amplitude (paper Figs. 4, 5)

# Grasping in clutter with via points, standard DMPs and ECVD-DMPs (Kroemer et al. section 3,
# Fig. 6; stage `validate_dmp`). The robot is validate.trial.world; world frame (m, rad, z up).
validate_dmp:
  seed: 0                       # the 45 scenes of the experiment
  check_seed: 7                 # 45 more that the tests never use, for the proposed method
  methods: [via_points, dmp, ecvd_dmp]
  check_methods: [ecvd_dmp]     # (all three: +90 trials, about 1 min on 2 cores)
  ablations: [ecvd_dmp_no_supervisor, ecvd_dmp_no_fields, ecvd_dmp_oracle]
  ablation_scenes: 15           # scenes of `seed`, evenly spread, that also run the ablations
  rerun_scenes: [12, 30]        # scenes of `seed` in out/rerun/validate_dmp.rrd
  scenes:                       # the 45 grasps and their clutter (sim.robot.clutter_scene)
    n_scenes: 45
    n_approach_yaws: 9
    n_heights: 5
    approach_yaw_range: [0.6, 1.6]  # rad: 0 from the robot's side, pi/2 its right
    approach_yaw_jitter: 0.05   # rad
    height_range: [-0.02, 0.05] # palm centre above the target centre (m)
    height_jitter: 0.005
    target_xy: [0.34, -0.04]
    target_xy_jitter: 0.02
    stand_size: [0.07, 0.07, 0.05]
    stand_rgba: [0.35, 0.35, 0.38, 1.0]
    n_obstacles: [2, 3]
    obstacle_kinds: [glass, box, bottle]
    sizes:                      # uniform ranges (m; footprint: radius, a box's side), masses (kg)
      glass: {footprint: [0.025, 0.040], height: [0.08, 0.14], mass: 0.15}
      bottle: {footprint: [0.028, 0.040], height: [0.18, 0.26], mass: 0.30}
      box: {footprint: [0.04, 0.07], height: [0.08, 0.20], mass: 0.20}
      bottle_body_fraction: 0.62
      bottle_neck_fraction: 0.40
    corridor:
      length: 0.25              # the approach corridor back from the grasp point (m)
      extension: 0.06           # ... and past it (the fingers around the target)
      half_width: 0.065         # the iCub's preshaped hand (fingertips 5-6.5 cm beside the palm)
    clearance_range: [0.01, 0.05]   # obstacle footprint outside the corridor (m)
    along_range: [-0.06, 0.06]  # first obstacle on a side, along the corridor (m)
    along_gap: [0.0, 0.04]
    min_gap: 0.01
    table_margin: 0.02
    start_keepout: [0.07, -0.24, 0.27, -0.27]   # the arm's start posture from above (x0 y0 x1 y1)
    start_keepout_radius: 0.06
    forearm_keepout: [0.03, 0.07, 0.17, 0.15]   # wrist (back, lateral), elbow (back, lateral)
    forearm_keepout_radius: 0.04
    max_tries: 2000
  vision:                       # stereo ECVDs of each scene at the start (sim.vision)
    render:                     # intrinsics: the eye camera of validate.trial.world.camera
      near: 0.04
      far: 3.0
      light_direction: [0.4, -0.3, 1.0]
      ambient: 0.55
      diffuse: 0.45
      specular: 0.0
    ecvd:
      edges: {sigma: 1.0, low: 0.02, high: 0.05}
      reference_eye: left
      max_depth: 1.5
      foreground_tolerance: 0.02
      stereo_tolerance_px: 1.5
      stereo_depth_tolerance: 0.01
      min_epipolar_sine: 0.7
      triangulation_tolerance: 0.03
      cell_px: 8
      n_orientation_bins: 8
      min_points: 4
      direction_support: 1
      max_thickness: 0.003
      pixel_noise_px: 0.5
      disparity_noise_px: 0.3
      direction_noise: 0.08726646259971647   # rad (5 deg)
      dropout: 0.2
      model_spacing: 0.01       # the target's ECVD model (section 3.1)
      pose_position_noise: 0.003
      pose_yaw_noise: 0.05235987755982988    # rad (3 deg)
    fixate_target: true
    include_robot: false
    target_from_model: true
  trial:                        # one grasp: approach (per method), then the same grasp for all
    approach:
      duration_s: 1.6           # tau of the DMPs and of the via-point path
      run_s: 2.2                # the DMPs are integrated this long (they converge after tau)
      orient_s: 1.0             # the palm turns to the grasp orientation over this time
      n_substeps: 2             # RK4 steps per control step
      pregrasp_m: 0.10          # via points: start -> 10 cm behind the grasp point -> grasp point
      hand_open: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # fully extended, thumb unopposed
      hand_field:               # ECVD hand detractor (section 2.2)
        rho: 3.0                # m^2
        sigma_d: 0.04           # m
        length: 0.05            # m, Nadaraya-Watson weights h = 1 / length^2
        component: all          # Y: the paper's [.]_Y in the task frame; all: the full radial push
        strength: {start: 0.0, end: 0.7, peak: 1.0, n_basis: 20, overlap: 0.5}  # first 70 %
        include_target: true
        # an ECVD is a small edge segment: its push comes from that segment (half the 1 cm
        # spacing of the model's and the oracle's descriptors; an 8 px cell at the scene's
        # 0.3-0.5 m is 1-1.5 cm), not from its edge line extended across the scene
        segment_half_length: 0.005
      finger_field:             # ECVD finger detractor (section 2.2)
        rho: 1.0
        sigma_c: 0.1            # m
        h_lengths: [0.03, 0.03, 0.03]   # m, finger frame (x along the finger, y palm normal, z)
        strength: {start: 0.7, end: 1.0, peak: 1.0, n_basis: 20, overlap: 0.5}  # last 30 %
      finger_goal:              # contact-plane finger goal (section 2.1)
        sigma: [0.05, 0.05, 0.05]   # m, descriptor weights in the finger frame
        min_in_plane: 0.5       # edges along the flexion axis do not inform the plane's gradient
        margin: 0.05            # closure short of the contact
        min_closure: 0.0
        max_closure: 0.6
    grasp:
      settle_tol: 0.005         # m: the palm this close to the grasp point ends the settle
      settle_s: 0.5
      squeeze: 0.06             # closure a motor's command may lead its measured one (a gentle grip)
      closing:
        # the thumb's distal phalanges (motor 2) curl with the fingers: the open thumb's tip is
        # 9.3 cm above the palm centre, 1.2 cm in front of the palm, so with the palm below
        # ~1 cm over the target centre it lands on the target's side (not over its top) and,
        # stuck there, would press the side 8-9 cm above the fingertips, a couple that topples
        # the target once the lift leaves the stand; curled, it presses the target's front face
        # toward the fingertips
        fingers: [0.0, 0.0, 0.9, 0.9, 0.9, 0.9, 0.9, 0.9, 0.0]
        fingers_s: 0.5
        grasp: [0.9, 0.6, 0.9, 0.9, 0.9, 0.9, 0.9, 0.9, 0.0]
        thumb_s: 0.6
      lift: {height_m: 0.22, speed: 0.25}   # m, m/s (minimum jerk)
      hold_s: 0.5
      rest_q: [0.069, 0.027, 1.007, -0.049]   # IK null space: the home posture's rest joints
    criteria:                   # success: lifted 15 cm clear of the stand, held by friction
      lift_height: 0.15
      hold_time: 0.3
      lift_detect: 0.02
      knock_distance: 0.05
      knock_tilt: 0.5
      closed_closure: 0.5
      contact_memory: 0.1
      max_penetration: 0.005    # m, deepest hand-target penetration while held ...
    push_m: 0.01                # the approach moved the target this far: an object collision
    push_tilt: 0.1              # rad
    penetration_window_s: 0.05  # ... sustained this long (one-step solver spikes do not count)
    timeout_s: 8.0
    hand_grid: 21               # fingertip table resolution (closures)
    oracle_spacing: 0.01        # m between the oracle's descriptors (ablation)
