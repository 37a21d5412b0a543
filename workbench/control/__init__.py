"""Model-based control: an identified model inverted for its control input (docs/design.md, "Control").

- :mod:`~workbench.control.limits`: actuator limits (amplitude, rate) and the admissible interval of a step;
- :mod:`~workbench.control.polynomial`: the polynomial NARX model solved for its command, step by step;
- :mod:`~workbench.control.rbf`: the RBF-NARX model inverted by Newton steps (torch autograd in ``rbf``);
- :mod:`~workbench.control.loop`: the tracking loop (feedback / feedforward) against a plant, its result;
- :mod:`~workbench.control.static`: the static inverse of a steady-state force–velocity–command map.
"""
