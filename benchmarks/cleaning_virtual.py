"""What cleaning replaces on the virtual stand: campaigns/paper-5hz.toml's runs ref and l020,
recorded afresh in a temporary folder, cleaned by the campaign's cleaning spec and, for
comparison, by the bare 3-sigma Hampel filter of the same window (no floor, no roughness).

Usage: ``uv run python benchmarks/cleaning_virtual.py``
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    from pipeline.config import load_campaign
    from pipeline.layout import Layout
    from pipeline.signal.cleaning import plan_cleaning, steady_probe, window_for
    from pipeline.signal.outliers import hampel
    from pipeline.stages.acquire import acquire
    from pipeline.store import read_raw_run

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "campaigns" / "paper-5hz.toml"
        path.parent.mkdir()
        shutil.copy(ROOT / "campaigns" / "paper-5hz.toml", path)
        campaign, layout = load_campaign(path), Layout(Path(tmp))
        acquire(layout, campaign, run_ids=["ref", "l020"])
        proc = campaign.processing
        for rid in ("ref", "l020"):
            raw = read_raw_run(layout.raw_run(campaign.id, rid))
            fs = float(raw.meta["sample_rate_hz"]["actual"])
            for ch, x in raw.channels.items():
                n = x.size
                window, _ = window_for(proc, fs)
                first = steady_probe(n, fs, proc.steady_window_s, window)
                spec, _ = plan_cleaning(proc, fs, n, x[first:], 0, "ac")
                new = spec.clean(x)
                bare = hampel(x, spec.window_samples, spec.threshold)
                spikes = np.abs(x - bare.cleaned) > 0.4 * 9.81  # the stand's spikes: 0.5-1.5 g
                print(
                    f"{rid} {ch}: {spec.window_samples}-sample window, threshold "
                    f"{spec.threshold:g}, floor {spec.floor:.3g} m/s^2: replaces {new.count} "
                    f"samples ({new.count / n:.3%}), {int(new.outlier[spikes].sum())} of the "
                    f"{int(spikes.sum())} injected spikes; the bare filter replaces {bare.count} "
                    f"({bare.count / n:.2%})"
                )


if __name__ == "__main__":
    main()
