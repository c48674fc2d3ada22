stages:
  record:
    cmd: pipeline record --params params.yaml --out data/raw --rerun out/rerun/record.rrd
    deps:
      - sim/human
      - stages/record.py
      - stages/recording_format.py
      - stages/record_view.py
    params:
      - record
    outs:
      - data/raw
      - out/rerun/record.rrd
