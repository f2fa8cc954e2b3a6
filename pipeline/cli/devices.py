"""``aptmd devices``: the NI-DAQmx devices present and what their analog inputs support."""

from __future__ import annotations

import dataclasses
import json
from typing import Annotated

import typer

from pipeline.cli.app import app, state


def _rates(info: object) -> str:
    low = getattr(info, "min_rate_hz", None)
    high = getattr(info, "max_single_rate_hz", None)
    if low is None and high is None:
        return ""
    return f"rates {_num(low)}-{_num(high)} Hz"


def _num(value: float | None) -> str:
    return "?" if value is None else f"{value:g}"


def _line(info: object) -> str:
    d = dataclasses.asdict(info)  # type: ignore[call-overload]
    head = f"{d['name']} ({d['product_type']})"
    if d["chassis"]:
        head += f" in {d['chassis']} slot {d['slot']}"
    if d["serial"]:
        head += f", serial {d['serial']}"
    if d["simulated"]:
        head += ", simulated"
    parts = []
    if d["ai_channels"]:
        parts.append("inputs " + ", ".join(c.split("/")[-1] for c in d["ai_channels"]))
    if rates := _rates(info):
        parts.append(rates)
    if d["couplings"]:
        parts.append("coupling " + "/".join(d["couplings"]))
    if d["iepe_currents_ma"]:
        parts.append("IEPE " + ", ".join(f"{v:g}" for v in d["iepe_currents_ma"]) + " mA")
    if d["simultaneous"]:
        parts.append("simultaneous sampling")
    return head + (": " + "; ".join(parts) if parts else "")


@app.command()
def devices(
    ctx: typer.Context,
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
) -> None:
    """List NI-DAQmx devices (chassis and modules) and what their inputs support.

    Without the NI-DAQmx driver, says so and what to do instead (exit status 1).

    Example: aptmd devices
    """
    from pipeline.acquire.daqmx import list_devices

    st = state(ctx)
    found = list_devices()
    if as_json:
        typer.echo(json.dumps([dataclasses.asdict(d) for d in found], indent=2))
        return
    if not found:
        st.info("No NI-DAQmx devices found (the driver is installed; check NI MAX).")
        return
    for info in found:
        typer.echo(_line(info))
