"""Adaptive retuning: policies that set the cable length from the measured response, the
actuator between command and cable, and runs of them through drifting scenarios.

- :mod:`pipeline.adaptive.policies`: the policy interface and the fixed, oracle, spectral
  peak-picking and zero-crossing policies;
- :mod:`pipeline.adaptive.actuator`: range, rate and acceleration limits, dead band, lag;
- :mod:`pipeline.adaptive.scenario`: drifting structure plus excitation;
- :mod:`pipeline.adaptive.runner`: one run, chunk by chunk (:func:`run_policy`);
- :mod:`pipeline.adaptive.metrics` and :mod:`pipeline.adaptive.study`: the study's numbers.
"""
