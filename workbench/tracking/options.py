"""What goes into a recording (the Hydra ``tracking`` group mirrors this dataclass)."""

from __future__ import annotations

from dataclasses import dataclass

APPLICATION_ID = "hysteresis-workbench"


@dataclass
class TrackingOptions:
    """``enabled``: write a recording at all; ``recording``: its file name in the run directory;
    ``application_id``: rerun application id; ``log_*``: which entity subtrees to log;
    ``active_tab``: the name of the tab the viewer opens on (None: the tab of the set whose loop the
    bounding structures show); a name the recording has no tab for is refused, naming its tabs."""

    enabled: bool = True
    recording: str = "recording.rrd"
    application_id: str = APPLICATION_ID
    log_data: bool = True
    log_loops: bool = True
    log_equilibria: bool = True
    log_selection: bool = True
    log_training: bool = True
    active_tab: str | None = None
