"""The shared axis options come from the parameter registry: every axis of ``model.PARAMETERS``
is an option of each command that sweeps, simulates or evaluates, with the registry's help,
and an axis added to the registry (a road's, a law's) becomes an option with no edit of the CLI."""

from __future__ import annotations

import typer
import typer.main
from typer.testing import CliRunner

from qcar_fast import model
from qcar_fast.cli import app
from qcar_fast.cli.options import AXES, SweepOptions, axis_options

runner = CliRunner()
AXIS_COMMANDS = (("grid",), ("simulate",), ("frequency",), ("sample",), ("evaluate",), ("optimize",))


def _command(words: tuple[str, ...]) -> object:
    command = typer.main.get_command(app)
    for word in words:
        command = command.commands[word]  # type: ignore[attr-defined]
    return command


def _option_names(command: object) -> list[str]:
    return [p.name for p in command.params if p.param_type_name == "option"]  # type: ignore[attr-defined]


def test_every_registry_axis_is_an_option_of_every_axis_command() -> None:
    for words in AXIS_COMMANDS:
        names = _option_names(_command(words))
        assert set(model.PARAMETERS) <= set(names), (words, set(model.PARAMETERS) - set(names))
        # in the registry's order: vehicle axes, then the road's, then the laws'
        order = [n for n in names if n in model.PARAMETERS]
        assert order[: len(model.VEHICLE_AXES)] == list(model.VEHICLE_AXES), words
        laws = [*model.LAW_AXES, *model.OPTIONAL_LAW_AXES]
        assert order[-len(laws) :] == laws, words
    vehicle = _option_names(_command(("plot", "transmissibility")))
    assert [n for n in vehicle if n in model.PARAMETERS] == list(model.VEHICLE_AXES)


def test_an_axis_option_says_the_registry_unit_default_and_roads() -> None:
    params = {p.name: p for p in _command(("grid",)).params}  # type: ignore[attr-defined]
    assert params["k1"].opts == ["--k1"] and params["k1"].metavar == "RANGE"
    assert params["k1"].help == "Suspension spring stiffness [N/m]. Default 16000:24000."
    assert params["step_height"].opts == ["--step-height"]
    assert params["step_height"].help.endswith("[m]. Default 0.1. Road step.")
    assert params["speed"].help.endswith("[m/s]. Default 10 (iso8608: 20). Roads bump, iso8608, profile.")
    simulate = {p.name: p for p in _command(("simulate",)).params}  # type: ignore[attr-defined]
    assert simulate["k1"].help.endswith("Default 20000.")  # simulate's default: the paper's middle case


def test_an_axis_added_to_the_registry_is_an_option_with_no_cli_edit(monkeypatch) -> None:
    toy = model.Parameter("m", "height of the toy road's ramp", 1e-6, 1.0, "positive", (0.02,))
    spring = model.Parameter("N/m", "toy progressive spring rate", 0.0, 1e9, "nonneg", (0.0,))
    monkeypatch.setitem(model.PARAMETERS, "ramp_height", toy)
    monkeypatch.setitem(model.PARAMETERS, "spring_rate", spring)
    monkeypatch.setitem(model.ROAD_AXES, "ramp", ("ramp_height", "speed"))
    monkeypatch.setattr(model, "LAW_AXES", (*model.LAW_AXES, "spring_rate"))
    received: list[SweepOptions] = []

    toy_app = typer.Typer()

    @toy_app.command()
    @axis_options()
    def sweep(n: int = 3, axes: SweepOptions = AXES, out: str = "x") -> None:
        received.append(axes)

    @toy_app.command()
    def other() -> None:  # a second command: typer then names the first by its function
        pass

    params = {p.name: p for p in typer.main.get_command(toy_app).commands["sweep"].params}  # type: ignore[attr-defined]
    assert params["ramp_height"].opts == ["--ramp-height"] and params["ramp_height"].metavar == "RANGE"
    assert params["ramp_height"].help == "Height of the toy road's ramp [m]. Default 0.02. Road ramp."
    assert params["speed"].help.endswith("Roads bump, iso8608, profile, ramp.")  # the new road lists it too
    assert params["spring_rate"].help == "Toy progressive spring rate [N/m]. Default 0."
    names = list(params)
    assert names.index("n") < names.index("ms") and names.index("stop_k") < names.index("spring_rate")
    assert names.index("sine_freq") < names.index("ramp_height") < names.index("road_class")
    assert names.index("spring_rate") < names.index("out")
    result = runner.invoke(toy_app, ["sweep", "--ramp-height", "0.03", "--spring-rate", "1e4:2e4", "--k1", "2e4"])
    assert result.exit_code == 0, result.output
    got = received[-1]
    assert got.texts["ramp_height"] == "0.03" and got.texts["spring_rate"] == "1e4:2e4" and got.texts["k1"] == "2e4"
    assert got.road == "step" and got.tire == "linear" and got.texts["ms"] is None
    assert got.given() == {"k1": "2e4", "ramp_height": "0.03", "spring_rate": "1e4:2e4"}
    refused = runner.invoke(toy_app, ["sweep", "--ramp-height", "5"])  # the registry's bounds, at parse time
    assert refused.exit_code == 2 and "ramp_height" in refused.output
