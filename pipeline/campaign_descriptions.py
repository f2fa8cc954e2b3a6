"""What each campaign key means, in words, for the JSON Schema and the campaign-file reference
(:mod:`pipeline.campaign_schema`); the kinds, defaults and rules come from the loader."""

from __future__ import annotations

# What each key means (its unit is in its name); the kinds, defaults and rules come from the
# loader.
DESCRIPTIONS = {
    "campaign": "Who and what the campaign is.",
    "campaign.id": "Names the campaign's folders under raw/, processed/ and reports/.",
    "campaign.title": "The report's title (default: the id).",
    "campaign.operator": "Free text, shown in the report.",
    "campaign.notes": "Free text, shown in the report (escaped, never read as HTML).",
    "stand": "The model of frame and pendulum (needed for simulation and the virtual stand).",
    "stand.frame_mass_kg": "Frame mass m_t.",
    "stand.pendulum_mass_kg": "Pendulum bob mass m_p (0: no pendulum).",
    "stand.frame_stiffness_n_per_m": "Frame stiffness k.",
    "stand.frame_damping_n_s_per_m": "Frame viscous damping c.",
    "stand.pendulum_damping_n_m_s": "Pendulum rotational damping c_p.",
    "stand.gravity_m_per_s2": "Gravity g.",
    "acquisition": "How runs are recorded (aptmd acquire), and the channels of every run "
    "(a campaign of foreign recordings may declare its channels through the runs' columns).",
    "acquisition.backend": '"daqmx" (NI hardware) or "virtual" (the simulated stand).',
    "acquisition.sample_rate_hz": "Sample rate requested from the hardware (required when "
    "aptmd records a run or a study).",
    "acquisition.duration_s": "Length of one recorded run (required when aptmd records a run "
    "or a study).",
    "acquisition.channels": "The channels, one [[acquisition.channels]] block each.",
    "acquisition.channels.name": "The column name everywhere downstream.",
    "acquisition.channels.role": "What the sensor measures: table, frame, pendulum, length (a "
    "cable-length sensor, in m) or other.",
    "acquisition.channels.physical_channel": "NI-DAQmx channel, e.g. cDAQ1Mod1/ai0 (daqmx).",
    "acquisition.channels.sensitivity_mv_per_g": "Accelerometer sensitivity (daqmx).",
    "acquisition.channels.range_g": "Input range, +- this value (daqmx; the virtual ADC too).",
    "acquisition.channels.coupling": "ac or dc input coupling (daqmx).",
    "acquisition.channels.iepe_current_ma": "IEPE excitation current (0: IEPE off; daqmx; "
    "0 for a length channel).",
    "acquisition.channels.sensitivity_v_per_m": "A length sensor's output per metre of cable "
    "(role length; daqmx, and for a recording in V).",
    "acquisition.channels.offset_v": "A length sensor's output at zero length (role length).",
    "acquisition.channels.range_v": "A length sensor's input range, +- this value (role length; "
    "daqmx; the virtual ADC too).",
    "acquisition.actuator": "The cable actuator of a run with a policy: its limits (the virtual "
    "stand's cable follows them) and, for daqmx, the analog output that commands it.",
    "acquisition.actuator.min_length_m": "Shortest cable length the actuator gives.",
    "acquisition.actuator.max_length_m": "Longest cable length the actuator gives.",
    "acquisition.actuator.max_rate_m_per_s": "Fastest cable speed.",
    "acquisition.actuator.max_accel_m_per_s2": "Largest cable acceleration.",
    "acquisition.actuator.dead_band_m": "A new command this close to the target is ignored.",
    "acquisition.actuator.lag_s": "First-order lag of the cable towards its target.",
    "acquisition.actuator.physical_channel": "NI-DAQmx analog output, e.g. cDAQ1Mod3/ao0 (daqmx).",
    "acquisition.actuator.volts_per_m": "Output volts per metre of cable (daqmx).",
    "acquisition.actuator.offset_v": "Output volts at zero length (daqmx).",
    "acquisition.actuator.min_v": "Lowest output voltage (daqmx).",
    "acquisition.actuator.max_v": "Highest output voltage (daqmx).",
    "acquisition.virtual.length_noise_rms_m": "A length sensor's noise.",
    "acquisition.virtual": "The simulated stand: realistic, seeded, deterministic.",
    "acquisition.virtual.seed": "Seed of every random stream (with the run id).",
    "acquisition.virtual.table_accel_amplitude_m_per_s2": "Table acceleration amplitude.",
    "acquisition.virtual.noise_rms_m_per_s2": "Sensor noise.",
    "acquisition.virtual.spikes_per_s": "Gross errors per second and channel.",
    "processing": "Cleaning and metrics settings; every key optional.",
    "processing.outlier_window_s": "Rolling-median window of the outlier filter.",
    "processing.outlier_threshold": "Outlier threshold in robust standard deviations.",
    "processing.settling_band": "Settling band: a fraction of the steady amplitude (a forced run) "
    "or of the peak (a free decay).",
    "processing.steady_window_s": "The final window where steady-state metrics are taken.",
    "processing.error_windows": "Successive intervals for the model-vs-experiment error.",
    "processing.length_window_s": "Savitzky-Golay window smoothing a measured cable length "
    "before it is differentiated for the matching case.",
    "processing.spectrum_max_hz": "Highest frequency of the spectra tables and PSD peaks "
    "(default: 1 kHz, at most each run's Nyquist frequency).",
    "runs": "The runs, one [[runs]] block each.",
    "runs.id": "Names the run's files.",
    "runs.label": "Shown in the report.",
    "runs.pendulum": '"free", "locked" (rides with the frame) or "absent" (no mass).',
    "runs.length_m": "Cable length l (omitted for foreign data).",
    "runs.excitation_hz": "Nominal excitation (the actual one is measured).",
    "runs.reference": "The run reductions are computed against.",
    "runs.activation_s": "When the damper is released or retuned.",
    "runs.table_accel_amplitude_m_per_s2": "Table amplitude for simulation and the virtual stand.",
    "runs.source": "A recording to ingest: relative to the campaign file, absolute, or under ~.",
    "runs.columns": "Channel name -> source column.",
    "runs.units": "Channel name -> unit, overriding what the file says.",
    "runs.time_column": "A source column holding time, s (CSV, LVM).",
    "runs.sample_rate_hz": "For files without a time column or rate.",
    "runs.note": "Free text kept with the run.",
    "runs.expected_peak_m_s2": "A peak measured elsewhere (e.g. a paper), compared in the report.",
    "runs.expected_note": "Where the expected peak comes from.",
    "runs.duration_s": "Length of this recorded run (default: acquisition.duration_s).",
    "runs.steady_window_s": "This run's steady window (default: processing.steady_window_s), "
    "e.g. the last seconds of a short or retuned run.",
    "runs.policy": "A retuning policy in the loop while the run records: nominal, peak-picking "
    "or zero-crossing (needs a frame and a length channel).",
    "runs.update_s": "The policy's update interval (default as a study's).",
    "runs.window_s": "The policy's identification window (default as a study's).",
    "runs.identify_low_hz": "Low edge of the band the policy searches.",
    "runs.identify_high_hz": "High edge of the band the policy searches.",
    "runs.drift": "ramp or step: how the virtual stand's frame changes (policy runs).",
    "runs.stiffness_change": "Fraction of [stand] k the virtual frame changes by (-0.2: 20 % "
    "softer; policy runs on the virtual stand).",
    "runs.damping_change": "Fraction of [stand] c the virtual frame changes by.",
    "runs.change_s": "When the virtual frame's change begins.",
    "runs.change_duration_s": "Duration of the ramp (or of a step's quick transition).",
    "studies": "Simulation-only studies shown in the report.",
    "studies.kind": "The study: activation (the paper's activation-time study).",
    "studies.length_m": "Cable length.",
    "studies.excitation_hz": "Excitation frequency.",
    "studies.activation_s": "Activation times, one simulation each.",
    "studies.duration_s": "Length of each simulation.",
}

# the keys of an adaptive study (docs/adaptive.md), where they differ from an activation study's
ADAPTIVE_DESCRIPTIONS = {
    "studies.kind": "The study: adaptive (retuning policies through a drifting scenario).",
    "studies.duration_s": "Length of each policy's simulation.",
    "studies.sample_rate_hz": "Simulation rate (default: acquisition.sample_rate_hz).",
    "studies.chunk_s": "The controller is stepped once per chunk.",
    "studies.excitation": "follow (the frame's current resonance), sweep, step, sine or random.",
    "studies.amplitude_m_per_s2": "Table amplitude (RMS for random; default: the virtual stand's).",
    "studies.start_hz": "Sweep start, frequency before a step, or the sine's frequency.",
    "studies.end_hz": "Sweep end, or frequency after a step.",
    "studies.low_hz": "Random excitation band, low edge.",
    "studies.high_hz": "Random excitation band, high edge.",
    "studies.seed": "Seed of the random excitation and of the controllers' sensor noise.",
    "studies.drift": "ramp or step: how the frame changes.",
    "studies.stiffness_change": "Fraction of [stand] k the frame changes by (-0.2: 20 % softer).",
    "studies.damping_change": "Fraction of [stand] c the frame changes by.",
    "studies.change_s": "When the change (and a frequency step) begins.",
    "studies.change_duration_s": "Ramp duration (a step: its quick transition).",
    "studies.policies": "The policies compared: none, nominal, best-fixed, oracle, "
    "peak-picking, zero-crossing.",
    "studies.fixed_lengths_m": "Extra fixed lengths compared.",
    "studies.update_s": "The identification controllers' update interval.",
    "studies.window_s": "The identification controllers' window.",
    "studies.identify_low_hz": "Low edge of the band the controllers search.",
    "studies.identify_high_hz": "High edge of the band the controllers search.",
    "studies.noise_rms_m_per_s2": "Sensor noise the controllers see.",
    "studies.objective": "What the best-fixed search minimises: rms (over the run) or steady.",
    "studies.steady_window_s": "The final window of the steady amplitude.",
    "studies.intervals": "The run cut into this many intervals for the amplitude table.",
    "studies.retune_tolerance_m": "Retuned when within this of the oracle's length.",
    "studies.robustness_samples": "Stands drawn around [stand] for the robustness comparison.",
    "studies.stiffness_spread": "Drawn k within +- this fraction (uniform).",
    "studies.pendulum_damping_spread": "Drawn c_p within +- this fraction (uniform).",
    "studies.robustness_seed": "Seed of the drawn stands.",
    "studies.actuator": "The cable actuator's limits and dynamics.",
    "studies.actuator.min_length_m": "Shortest cable length.",
    "studies.actuator.max_length_m": "Longest cable length.",
    "studies.actuator.max_rate_m_per_s": "Fastest cable speed.",
    "studies.actuator.max_accel_m_per_s2": "Largest cable acceleration.",
    "studies.actuator.dead_band_m": "A new command this close to the target is ignored.",
    "studies.actuator.lag_s": "First-order lag of the cable towards its target.",
}


def description(dotted: str, variant: str | None) -> str | None:
    """What a key means, for its study kind (``variant``) where it has one."""
    if variant == "adaptive":
        return ADAPTIVE_DESCRIPTIONS.get(dotted)
    return DESCRIPTIONS.get(dotted)
