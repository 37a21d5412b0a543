"""Neural state-space model trained on the simulation error, with an encoder of the initial state
(Beintema, Schoukens & Tóth 2021; docs/design.md, "Neural state-space baseline"). Imports torch: the pipeline
adapter ``workbench.pipelines.neural_ss`` imports this package on first use only."""
