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
  dmp:
    cmd: pipeline dmp --params params.yaml --out out/rerun/dmp.rrd --metrics out/metrics/dmp.json
    deps:
      - stages/dmp_demo.py
      - models/dmp
      - models/ecvd
    params:
      - dmp
    outs:
      - out/rerun/dmp.rrd
    metrics:
      - out/metrics/dmp.json:
          cache: false
