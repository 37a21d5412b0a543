# rerun recording of the run (recording.rrd in the run directory).
defaults:
  - tracking_schema
  - _self_
enabled: true
