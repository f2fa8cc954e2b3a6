"""``aptmd tune``: the tuned cable length and pendulum damping for a frame."""

from __future__ import annotations

import json
import math
from typing import TYPE_CHECKING, Annotated, Any

import typer

from pipeline.cli.app import app, state

if TYPE_CHECKING:
    from pipeline.model import StandParameters

DETUNING = (-0.3, -0.2, -0.1, -0.05, 0.0, 0.05, 0.1, 0.2, 0.3)


def _stand(
    ctx: typer.Context,
    campaign: str | None,
    frame_hz: float | None,
    stiffness: float | None,
    frame_mass: float | None,
    pendulum_mass: float | None,
    gravity: float | None,
    frame_damping_ratio: float | None = None,
) -> Any:
    """Stand parameters from a campaign and/or the options (options override the campaign)."""
    from pipeline.errors import ConfigError
    from pipeline.model import StandParameters
    from pipeline.stages.simulation_files import stand_parameters

    base = None
    if campaign is not None:
        st = state(ctx)
        base, _ = stand_parameters(st.campaign(campaign), st.layout(), "auto")
    changes = {
        k: v
        for k, v in {
            "frame_mass_kg": frame_mass,
            "pendulum_mass_kg": pendulum_mass,
            "gravity_m_per_s2": gravity,
        }.items()
        if v is not None
    }
    if base is None:
        if frame_mass is None or pendulum_mass is None:
            raise ConfigError("give --frame-mass and --pendulum-mass (kg), or a CAMPAIGN")
        if frame_hz is None and stiffness is None:
            raise ConfigError("give --frame-hz or --stiffness for the frame, or a CAMPAIGN")
        base = StandParameters(frame_mass, pendulum_mass, 1.0, 0.0, 0.0)
    stand = base.replace(**changes)
    if frame_hz is not None and stiffness is not None:
        raise ConfigError("give --frame-hz or --stiffness, not both")
    if frame_hz is not None:
        if not 0 < frame_hz < math.inf:
            raise ConfigError(f"--frame-hz {frame_hz!r} must be a finite frequency > 0 Hz")
        stiffness = stand.frame_mass_kg * (2 * math.pi * frame_hz) ** 2
    if stiffness is not None:
        stand = stand.replace(frame_stiffness_n_per_m=stiffness)
    if frame_damping_ratio is not None:
        critical = 2 * math.sqrt(stand.frame_stiffness_n_per_m * stand.frame_mass_kg)
        stand = stand.replace(frame_damping_n_s_per_m=frame_damping_ratio * critical)
    return stand


OPTIONS = {
    "frame_mass_kg": "--frame-mass",
    "pendulum_mass_kg": "--pendulum-mass",
    "frame_stiffness_n_per_m": "--stiffness (or --frame-hz)",
    "frame_damping_n_s_per_m": "--frame-damping-ratio",
    "gravity_m_per_s2": "--gravity",
}


def _within_limits(stand: StandParameters, lengths: list[float]) -> None:
    """The campaign file's limits for a stand and a cable (a pendulum mass or a length of
    1e300 overflowed the model: an OverflowError traceback)."""
    from pipeline.config_rules import MAX_LENGTH_M, MIN_LENGTH_M, RANGES
    from pipeline.errors import ConfigError

    for rule, low, high, unit in RANGES:
        section, name = rule.rsplit(".", 1)
        if section != "stand":
            continue
        value = getattr(stand, name)
        if not low <= value <= high:  # NaN too
            raise ConfigError(
                f"{OPTIONS.get(name, name)}: {name} = {value:g} {unit} is outside {low:g} to "
                f"{high:g} {unit}, far outside any shake-table stand; check the value and its unit"
            )
    for value in lengths:
        if not MIN_LENGTH_M <= value <= MAX_LENGTH_M:
            raise ConfigError(
                f"--length {value:g}: a cable length must be from {MIN_LENGTH_M:g} to "
                f"{MAX_LENGTH_M:g} m"
            )


def design(stand: StandParameters, lengths: list[float] | None) -> dict[str, Any]:
    """The design document: tuned length and damping, and the mistuning table."""
    from pipeline import model

    length = model.tuned_length_m(stand)
    damping = model.optimal_pendulum_damping_n_m_s(stand, length)
    designed = stand.replace(pendulum_damping_n_m_s=damping)  # the damper as designed
    table = model.mistuning_table(designed, lengths or [length * (1 + d) for d in DETUNING])
    return {
        "frame_frequency_hz": stand.frame_frequency_hz,
        "mass_ratio": stand.mass_ratio,
        "tuned_length_m": length,
        "pure_absorber_length_m": model.pure_absorber_length_m(
            stand.frame_frequency_hz, stand.gravity_m_per_s2
        ),
        "optimal_damping_ratio": model.optimal_damping_ratio(stand.mass_ratio),
        "optimal_pendulum_damping_n_m_s": damping,
        "stand": stand.as_dict(),
        "mistuning": table.to_dict(orient="records"),
    }


def _print(doc: dict[str, Any]) -> None:
    typer.echo(
        f"frame {doc['frame_frequency_hz']:.4g} Hz, mass ratio {doc['mass_ratio']:.4g}\n"
        f"tuned length (Den Hartog)   {doc['tuned_length_m'] * 100:.4g} cm\n"
        f"pure absorber length        {doc['pure_absorber_length_m'] * 100:.4g} cm\n"
        f"pendulum damping            {doc['optimal_pendulum_damping_n_m_s']:.4g} N m s "
        f"(damping ratio {doc['optimal_damping_ratio']:.3g})\n"
    )
    typer.echo(
        f"{'length cm':>10} {'detuning %':>11} {'peak |T|':>9} {'at Hz':>7} {'|T| at f0':>10}"
    )
    for row in doc["mistuning"]:
        typer.echo(
            f"{row['length_m'] * 100:>10.3f} {row['detuning_pct']:>11.1f} "
            f"{row['peak_transmissibility']:>9.3f} {row['peak_frequency_hz']:>7.3f} "
            f"{row['transmissibility_at_excitation']:>10.3f}"
        )
    typer.echo(
        "\npeak |T|: largest frame/table transmissibility over frequency; |T| at f0: at the "
        "frame frequency; the pendulum damping as designed, the frame damping as given."
    )


@app.command()
def tune(
    ctx: typer.Context,
    campaign: Annotated[
        str | None, typer.Argument(help="Optional campaign (file or id) giving the stand.")
    ] = None,
    frame_hz: Annotated[float | None, typer.Option(help="Frame natural frequency, Hz.")] = None,
    stiffness: Annotated[float | None, typer.Option(help="Frame stiffness k, N/m.")] = None,
    frame_mass: Annotated[float | None, typer.Option(help="Frame mass m_t, kg.")] = None,
    pendulum_mass: Annotated[float | None, typer.Option(help="Pendulum mass m_p, kg.")] = None,
    gravity: Annotated[float | None, typer.Option(help="Gravity, m/s^2 (9.81).")] = None,
    frame_damping_ratio: Annotated[
        float | None, typer.Option(help="Frame damping ratio (default: the campaign's, or 0).")
    ] = None,
    length: Annotated[
        list[float] | None,
        typer.Option("--length", help="Lengths (m) for the mistuning table (repeatable)."),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the design as JSON.")] = False,
) -> None:
    """Design the damper: tuned cable length and pendulum damping, and a mistuning table.

    Den Hartog's optimum of the exactly equivalent two-mass absorber: l = g (1 + mu)^2 m_t / k
    and c_p = l^2 2 zeta m_p sqrt(g / l). The stand comes from the options, or from a campaign
    (fitted parameters when present) with the options overriding it.

    Example: aptmd tune --frame-hz 5 --frame-mass 0.7 --pendulum-mass 0.1
    """
    stand = _stand(
        ctx, campaign, frame_hz, stiffness, frame_mass, pendulum_mass, gravity, frame_damping_ratio
    )
    _within_limits(stand, length or [])
    doc = design(stand, length)
    if as_json:
        typer.echo(json.dumps(doc, indent=2))
        return
    _print(doc)
