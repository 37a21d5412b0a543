"""Datasets: a frozen record of named input channels and one output.

Contract shared by every pipeline (see docs/design.md). The data
recipe (scaling, noise, splits, CSV loading) lives in this module too:

- ``derive_channel``: named transforms, e.g. ``"v"`` (velocity of ``x``) and
  ``"sign(v)"``, so a config can say ``inputs: [E, v, sign(v)]``;
- ``Scaling``: max-abs per channel fitted on the identification set (or none);
- ``add_noise``: additive Gaussian noise, std a fraction of each signal's std;
- ``DataBundle``: identification set + ordered validation sets + scaling + fingerprint;
- builders with ``.build(seed) -> DataBundle``: ``MRDamperData`` (the recipe of
  Martins & Aguirre 2016, section 4, on the Spencer et al. 1997 damper) and
  ``CSVData`` (recorded data), ``BoucWenData`` (the Noël–Schoukens Bouc–Wen oscillator benchmark);
- ``save_bundle`` / ``load_bundle`` (npz + JSON, no pickle), ``save_csv``.

Order of operations (both builders): measured channels (simulated or read) ->
noise on the measured channels -> derived channels (so ``sign(v)`` is the sign
of the *noisy* velocity, exactly what a user of measured data would compute) ->
scaling fitted on the identification set and applied to every set.

Only ``save_bundle``, ``load_bundle``, ``save_csv``, ``read_csv`` and
``CSVData.build`` touch files; nothing prints.
"""

from __future__ import annotations

from workbench.core.dataset import Dataset
from workbench.data.bundle import BUNDLE_KIND, BUNDLE_VERSION, DataBundle, fingerprint, load_bundle, save_bundle
from workbench.data.channels import channel_unit, derive_channel, make_dataset
from workbench.data.damper import DAMPER_UNITS, VALIDATION_SETS, DamperSets, MRDamperData, Simulation
from workbench.data.noise import add_noise
from workbench.data.oscillator import OSCILLATOR_UNITS, BoucWenData, Multisine, Sweep
from workbench.data.recorded import CSVData, CSVFile, CSVSets, read_csv, save_csv
from workbench.data.scaling import SCALING_KINDS, Scaling

__all__ = [
    "BUNDLE_KIND",
    "BUNDLE_VERSION",
    "BoucWenData",
    "CSVData",
    "CSVFile",
    "CSVSets",
    "DAMPER_UNITS",
    "DamperSets",
    "DataBundle",
    "Dataset",
    "MRDamperData",
    "Multisine",
    "OSCILLATOR_UNITS",
    "SCALING_KINDS",
    "Scaling",
    "Simulation",
    "Sweep",
    "VALIDATION_SETS",
    "add_noise",
    "channel_unit",
    "derive_channel",
    "fingerprint",
    "load_bundle",
    "make_dataset",
    "read_csv",
    "save_bundle",
    "save_csv",
]
