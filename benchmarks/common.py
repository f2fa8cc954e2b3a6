"""What the benchmark scripts share. Imported first: BLAS then runs on one thread, as in the
``aptmd`` command (``pipeline/blas.py``), so that the benchmarks time what users run."""

from pipeline.blas import one_thread

one_thread()

# The consistent stand of docs/model.md (frame alone at 5.000 Hz, damping ratio 0.04).
STAND_TOML = """\
[stand]
frame_mass_kg = 0.7
pendulum_mass_kg = 0.1
frame_stiffness_n_per_m = 690.8723
frame_damping_n_s_per_m = 1.759292
pendulum_damping_n_m_s = 3.543558e-4
gravity_m_per_s2 = 9.81
"""
