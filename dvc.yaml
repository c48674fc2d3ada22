# What DVC hashes (outs, metrics, plots) is a function of the code and params.yaml alone, byte
# for byte, so that dvc.lock is the same after `make reproduce` on any machine. What a run measures
# of its machine or of the moment is written beside them and not declared: the wall-clock timings
# (out/timing/), the Rerun recordings (out/rerun/*.rrd: chunk ids and log times are new on every
# run) and the report's pages, which show both (out/report/report.html, report.md); the report
# stage's output is out/report/contents.json, its sections and the hashes of what it read.
stages:
  record:
    foreach: ${source.generate}
    do:
      cmd: pipeline record --params params.yaml --out ${source.raw} --rerun out/rerun/record.rrd
      deps:
        - sim/human
        - recording
        - artifacts
        - stages/record.py
        - views/record.py
        - sim/__init__.py
        - stages/__init__.py
        - models/__init__.py
        - models/min_jerk.py
      params:
        - ${item}
      outs:
        - ${source.raw}
  preprocess:
    cmd: pipeline preprocess --params params.yaml --raw ${source.raw} --out data/clean --metrics out/metrics/preprocess.json --rerun out/rerun/preprocess.rrd
    deps:
      - analysis/__init__.py
      - analysis/transitions.py
      - ${source.raw}
      - recording
      - preprocessing
      - artifacts
      - stages/preprocess.py
      - views/preprocess.py
      - stages/__init__.py
      - models/__init__.py
      - models/min_jerk.py
    params:
      - preprocess
    outs:
      - data/clean/trials.parquet
      - data/clean/samples.parquet
      - data/clean/margins.parquet
      - data/clean/gaze.parquet
    metrics:
      - out/metrics/preprocess.json:
          cache: false
  analyze:
    cmd: pipeline analyze --params params.yaml --clean data/clean --raw ${source.raw} --out out/report --metrics out/metrics/analyze.json --plots out/plots
    deps:
      - analysis/transitions.py
      - data/clean/trials.parquet
      - data/clean/samples.parquet
      - data/clean/margins.parquet
      - data/clean/gaze.parquet
      - ${source.raw}
      - stages/analyze.py
      - analysis/cohort_analysis.py
      - analysis/lag.py
      - analysis/anova.py
      - analysis/mixed_model.py
      - analysis/bootstrap.py
      - analysis/effort.py
      - analysis/safety.py
      - analysis/truth.py
      - recording/reader.py
      - analysis/__init__.py
      - artifacts
      - preprocessing
      - recording/__init__.py
      - recording/errors.py
      - recording/limits.py
      - recording/mcap_scan.py
      - recording/schemas.py
      - recording/vocabulary.py
      - stages/__init__.py
      - models/__init__.py
      - models/min_jerk.py
    params:
      - analysis.lag
      - analysis.stats
    outs:
      - out/report/analysis.json
      - out/report/lags.parquet
      - out/report/d_safety.json
      - out/report/human_lag.json
    metrics:
      - out/metrics/analyze.json:
          cache: false
    plots:
      - out/plots/lags.csv:
          cache: false
          x: subject
          y: lag_target
          template: scatter
          title: Gaze-to-target lag per trial (% of the arm's movement time)
  report:
    cmd: >-
      pipeline report --params params.yaml --analysis out/report/analysis.json --clean data/clean
      --preprocess-metrics out/metrics/preprocess.json --models out/models --trials out/trials
      --timing out/timing --out out/report
    deps:
      - models/gated.py
      - out/report/analysis.json
      - out/report/lags.parquet
      - data/clean/trials.parquet
      - data/clean/samples.parquet
      - out/metrics/preprocess.json
      - out/models/selection.json
      - out/models/evaluation.json
      - out/models/eye.npz
      - out/models/arm.npz
      - out/models/hand.npz
      - out/models/cds.npz
      - out/trials
      - stages/report.py
      - analysis/report.py
      - analysis/report_inputs.py
      - analysis/report_sections
      - analysis/figures.py
      - analysis/figures_models.py
      - analysis/figures_robot.py
      - analysis/figures_stats.py
      - analysis/paper_values.py
      - learning/demos.py
      - models/model_io.py
      - models/seds.py
      - models/cds.py
      - models/gmr.py
      - models/selection.py
      - analysis/__init__.py
      - artifacts
      - learning/__init__.py
      - models/__init__.py
      - models/dmp
      - models/rest_posture.py
      - recording/__init__.py
      - recording/vocabulary.py
      - sim/__init__.py
      - sim/human
      - stages/__init__.py
      - models/min_jerk.py
    params:
      - report
      - source
      - record
    outs:
      - out/report/contents.json:
          cache: false
  train:
    cmd: pipeline train --params params.yaml --clean data/clean --models out/models --metrics out/metrics/train.json --rerun out/rerun/train.rrd --plots out/plots --timing out/timing
    deps:
      - analysis/transitions.py
      - models/gated.py
      - data/clean/trials.parquet
      - data/clean/samples.parquet
      - data/clean/margins.parquet
      - data/clean/gaze.parquet
      - stages/train.py
      - learning
      - views/train.py
      - models/seds.py
      - models/gmr.py
      - models/cds.py
      - models/rest_posture.py
      - models/selection.py
      - models/model_io.py
      - analysis/lag.py
      - analysis/paper_values.py
      - analysis/__init__.py
      - artifacts
      - models/__init__.py
      - models/dmp
      - preprocessing
      - recording/__init__.py
      - recording/errors.py
      - recording/limits.py
      - recording/mcap_scan.py
      - recording/reader.py
      - recording/schemas.py
      - recording/vocabulary.py
      - stages/__init__.py
      - models/min_jerk.py
    params:
      - train
      - analysis.lag
      - analysis.convergence
    outs:
      - out/models/cds.npz
      - out/models/eye.npz
      - out/models/arm.npz
      - out/models/hand.npz
      - out/models/coupling_ea.npz
      - out/models/coupling_ah.npz
      - out/models/rest_posture.npz
      - out/models/selection.json
      - out/models/evaluation.json
    metrics:
      - out/metrics/train.json:
          cache: false
    plots:
      - out/plots/cv_curves.csv:
          cache: false
          x: n_components
          y: mean_rmse
          template: linear
          title: Held-out trajectory RMSE over the number of Gaussians, per DS and option
  validate:
    cmd: pipeline validate --params params.yaml --models out/models --d-safety out/report/d_safety.json --human-lag out/report/human_lag.json --out out/trials --metrics out/metrics/validate_cds.json --rerun out/rerun/validate_cds.rrd --experiment cds --plots out/plots --timing out/timing
    deps:
      - analysis/transitions.py
      - models/gated.py
      - recording/__init__.py
      - recording/vocabulary.py
      - out/models/cds.npz
      - out/models/rest_posture.npz
      - out/report/d_safety.json
      - out/report/human_lag.json
      - sim/robot
      - stages/validate.py
      - views/validate.py
      - analysis/robot_trials.py
      - analysis/paper_values.py
      - models/cds.py
      - models/rest_posture.py
      - models/gmr.py
      - models/seds.py
      - models/model_io.py
      - analysis/__init__.py
      - analysis/lag.py
      - artifacts
      - models/__init__.py
      - models/dmp
      - sim/__init__.py
      - stages/__init__.py
    params:
      - validate
      - analysis.convergence
      - analysis.lag
    outs:
      - out/trials/cds.parquet
      - out/trials/cds_summary.json
    metrics:
      - out/metrics/validate_cds.json:
          cache: false
    plots:
      - out/plots/validate_cds.csv:
          cache: false
          x: scenario
          y: success_rate
          template: bar_horizontal_sorted
          title: Robot success per scenario (CDS on the simulated iCub)
  train_dmp:
    cmd: pipeline train_dmp --params params.yaml --clean data/clean --models out/models --metrics out/metrics/train_dmp.json
    deps:
      - analysis/__init__.py
      - analysis/transitions.py
      - learning/demos.py
      - models/gated.py
      - data/clean/trials.parquet
      - data/clean/samples.parquet
      - stages/train_dmp.py
      - learning/dmp_demos.py
      - models/dmp
      - models/model_io.py
      - sim/robot/hand.py
      - artifacts
      - learning/__init__.py
      - models/__init__.py
      - models/cds.py
      - models/gmr.py
      - models/rest_posture.py
      - models/seds.py
      - preprocessing
      - recording/__init__.py
      - recording/errors.py
      - recording/limits.py
      - recording/mcap_scan.py
      - recording/reader.py
      - recording/schemas.py
      - recording/vocabulary.py
      - sim/__init__.py
      - sim/robot/__init__.py
      - sim/robot/collision_shapes.py
      - sim/robot/icub_model.py
      - stages/__init__.py
      - models/min_jerk.py
    params:
      - train_dmp
    outs:
      - out/models/dmp_standard.npz
      - out/models/dmp_ecvd.npz
    metrics:
      - out/metrics/train_dmp.json:
          cache: false
  validate_dmp:
    cmd: pipeline validate_dmp --params params.yaml --models out/models --out out/trials --metrics out/metrics/validate_dmp.json --rerun out/rerun/validate_dmp.rrd --timing out/timing
    deps:
      - models/gated.py
      - recording/__init__.py
      - recording/vocabulary.py
      - out/models/dmp_standard.npz
      - out/models/dmp_ecvd.npz
      - stages/validate_dmp.py
      - sim/robot
      - sim/vision
      - sim/shapes.py
      - models/dmp
      - models/ecvd
      - models/model_io.py
      - analysis/clutter_trials.py
      - analysis/paper_values.py
      - views/validate_dmp.py
      - analysis/__init__.py
      - artifacts
      - models/__init__.py
      - models/cds.py
      - models/gmr.py
      - models/rest_posture.py
      - models/seds.py
      - sim/__init__.py
      - stages/__init__.py
    params:
      - validate_dmp
      - validate.trial.world
    outs:
      - out/trials/dmp.parquet
      - out/trials/dmp_summary.json
    metrics:
      - out/metrics/validate_dmp.json:
          cache: false
