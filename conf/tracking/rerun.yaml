# rerun recording of the run (recording.rrd in the run directory).
defaults:
  - tracking_schema
  - _self_
enabled: true
# the tab the viewer opens on: a validation set's name (sine_1hz), "bounding structures", "model validation",
# "selection & training", "summary & models" (or "compensation: <demand>"); null: the tab of the set whose
# loop the bounding structures show. A name the recording has no tab for is refused, listing the tabs.
active_tab: null
