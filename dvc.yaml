stages:
  record:
    cmd: pipeline record --params params.yaml --out data/raw --rerun out/rerun/record.rrd
    deps:
      - sim/human
      - recording
      - artifacts
      - stages/record.py
      - views/record.py
    params:
      - record
    outs:
      - data/raw
      - out/rerun/record.rrd
  dmp:
    cmd: pipeline dmp --params params.yaml --out out/rerun/dmp.rrd --metrics out/metrics/dmp.json
    deps:
      - stages/dmp.py
      - views/dmp.py
      - models/dmp
      - models/ecvd
    params:
      - dmp
    outs:
      - out/rerun/dmp.rrd
    metrics:
      - out/metrics/dmp.json:
          cache: false
  preprocess:
    cmd: pipeline preprocess --params params.yaml --raw data/raw --out data/clean --metrics out/metrics/preprocess.json --rerun out/rerun/preprocess.rrd
    deps:
      - data/raw
      - recording
      - preprocessing
      - artifacts
      - stages/preprocess.py
      - views/preprocess.py
    params:
      - preprocess
    outs:
      - data/clean/trials.parquet
      - data/clean/samples.parquet
      - data/clean/margins.parquet
      - out/rerun/preprocess.rrd
    metrics:
      - out/metrics/preprocess.json:
          cache: false
  analyze:
    cmd: pipeline analyze --params params.yaml --clean data/clean --raw data/raw --out out/report
    deps:
      - data/clean/trials.parquet
      - data/clean/samples.parquet
      - data/clean/margins.parquet
      - data/raw
      - stages/analyze.py
      - analysis/cohort_analysis.py
      - analysis/lag.py
      - analysis/anova.py
      - analysis/effort.py
      - analysis/safety.py
      - analysis/truth.py
      - recording/reader.py
    params:
      - analysis.lag
      - analysis.stats
    outs:
      - out/report/lags.parquet
      - out/report/d_safety.json
    metrics:
      - out/report/analysis.json:
          cache: false
  report:
    cmd: pipeline report --params params.yaml --analysis out/report/analysis.json --clean data/clean --out out/report
    deps:
      - out/report/analysis.json
      - out/report/lags.parquet
      - data/clean/samples.parquet
      - stages/report.py
      - analysis/report.py
      - analysis/figures.py
      - analysis/paper_values.py
    params:
      - report
    outs:
      - out/report/report.html
      - out/report/report.md
  train:
    cmd: pipeline train --params params.yaml --clean data/clean --models out/models --metrics out/metrics/train.json --rerun out/rerun/train.rrd
    deps:
      - data/clean/trials.parquet
      - data/clean/samples.parquet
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
    params:
      - train
      - analysis.lag
      - analysis.convergence
    outs:
      - out/models
      - out/rerun/train.rrd
    metrics:
      - out/metrics/train.json:
          cache: false
  validate:
    cmd: pipeline validate --params params.yaml --models out/models --d-safety out/report/d_safety.json --out out/trials --metrics out/metrics/validate_cds.json --rerun out/rerun/validate_cds.rrd --experiment cds
    deps:
      - out/models
      - out/report/d_safety.json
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
    params:
      - validate
      - analysis.convergence
    outs:
      - out/trials/cds.parquet
      - out/rerun/validate_cds.rrd
    metrics:
      - out/metrics/validate_cds.json:
          cache: false
