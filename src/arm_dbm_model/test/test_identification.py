"""identification.identify as a function: the same models file as dbm_identify, known truth, errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from arm_dbm_model.identification import (
    IdentificationError,
    IdentifyOptions,
    Series,
    identify,
    write_figure,
)
from arm_dbm_model.identify_cli import main
from arm_dbm_model.models_io import load_models, save_models
from arm_dbm_model.prbs import prbs_multilevel
from arm_dbm_model.synthetic import simulate, table2

MODELS = table2()
JOINTS = ("slew", "shoulder", "elbow", "wrist")


def _write_csv(path: Path, series: dict[str, tuple[np.ndarray, np.ndarray]]) -> None:
    """Write a CSV as dbm_identify reads it (``repr``: every double exactly)."""
    names = list(series)
    rows = ["t," + ",".join(f"u_{j},y_{j}" for j in names)]
    n = len(series[names[0]][0])
    for k in range(n):
        values = [f"{float(series[j][0][k])!r},{float(series[j][1][k])!r}" for j in names]
        rows.append(f"{0.04 * k:.2f}," + ",".join(values))
    path.write_text("\n".join(rows) + "\n")


def _read_csv(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Read the CSV back with numpy (not with the CLI's reader), joints in the CLI's (sorted) order."""
    data = np.genfromtxt(path, delimiter=",", names=True)
    names = sorted(n[2:] for n in data.dtype.names if n.startswith("u_"))
    return {j: (np.asarray(data[f"u_{j}"]), np.asarray(data[f"y_{j}"])) for j in names}


def _four_joints() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    out = {}
    for i, j in enumerate(JOINTS):
        u, y, _ = simulate(MODELS[j], seed=i + 3)
        out[j] = (u, y + 10.0 * i)  # released away from 0
    return out


def _slew_multilevel() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    true = load_models().joints["slew"].sdp
    assert true is not None
    u = prbs_multilevel(1500, clock=3, seed=4)
    x = true.simulate(u)
    return {"slew": (u, x + 0.05 * np.std(x) * np.random.default_rng(4).standard_normal(x.size))}


def _without_created(path: Path) -> list[str]:
    return [line for line in path.read_text().splitlines() if "created:" not in line]


CASES = {
    "search": (_four_joints, [], {}, 0),
    "motor_gravity_integrator_skip": (
        _four_joints,
        ["--coordinates", "motor", "--gravity", "shoulder,elbow", "--integrator", "elbow", "--skip", "20"],
        {"coordinates": "motor", "gravity": ("shoulder", "elbow"), "integrator": ("elbow",)}, 20),
    "absolute_no_offset_ranges": (
        _four_joints,
        ["--absolute", "--no-offset", "--max-n", "2", "--max-m", "2", "--min-delay", "0", "--max-delay", "4",
         "--kappa", "0.05", "--top", "3", "--no-speed-check"],
        {"form": "absolute", "offset": False, "max_n": 2, "max_m": 2, "min_delay": 0, "max_delay": 4,
         "kappa": 0.05, "top": 3, "speed_check": False}, 0),
    "fixed_structure_sdp": (
        _slew_multilevel, ["--structure", "2", "1", "1", "--sdp"], {"structure": (2, 1, 1), "sdp": True}, 0),
}


@pytest.mark.parametrize("case", list(CASES))
def test_identify_and_the_cli_write_the_same_models_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str
) -> None:
    make, argv, fields, skip = CASES[case]
    csv = tmp_path / "data.csv"
    _write_csv(csv, make())
    by_cli = tmp_path / "cli.yaml"
    assert main([str(csv), "--out", str(by_cli), *argv]) == 0
    printed = capsys.readouterr().out
    series = Series(_read_csv(csv), sample_time=0.04, skip=skip, source=f"CSV {csv.name}")
    result = identify(series, IdentifyOptions(**fields))
    by_fn = tmp_path / "fn.yaml"
    save_models(result.models, by_fn)
    assert _without_created(by_fn) == _without_created(by_cli)
    assert printed == result.text + f"\nwrote {by_cli}\n"  # the CLI prints the function's text
    # the result's statistics are the models file's
    ms = load_models(by_cli)
    for j, fit in result.joints.items():
        assert ms.joints[j].linear_stats["rt2"] == fit.rt2
        assert fit.models.linear is not None and ms.joints[j].linear is not None
        assert ms.joints[j].linear.structure == fit.models.linear.structure
        assert (fit.search is None) == ("structure" in fields)


def test_identify_recovers_table2_and_reports_the_fits(tmp_path: Path) -> None:
    """Known truth: Table 2's linear models driven by PRBS, 5 % output noise, absolute form."""
    data = {j: simulate(MODELS[j], seed=3)[:2] for j in JOINTS}
    lines: list[str] = []
    result = identify(Series(data), IdentifyOptions(form="absolute", max_n=2, max_m=2), log=lines.append)
    assert lines == result.lines and result.text == "\n".join(lines)
    for j in JOINTS:
        fit = result.joints[j]
        true = MODELS[j]
        assert fit.result.structure == true.structure, j
        se = np.r_[fit.result.a_se, fit.result.b_se]
        assert np.all(np.abs(fit.result.model.theta - true.theta) < 5 * se + 1e-9), j  # 5 standard errors
        assert fit.rt2 > 0.99 and fit.search is not None and fit.search.best is fit.result
        assert f"== {j}: 2000 samples" in result.text
    assert result.models.form == "absolute" and result.models.provenance["tool"].startswith("dbm_identify")
    fig = tmp_path / "fig.png"
    write_figure(result, fig)
    assert fig.stat().st_size > 10_000


def test_an_unstable_model_is_flagged_in_the_result() -> None:
    from arm_dbm_model.prbs import prbs_binary
    from arm_dbm_model.tf import TransferFunction

    unstable = TransferFunction((-1.01,), (0.01,), 1)
    u = prbs_binary(400, 50.0, clock=3, seed=4)
    y = unstable.simulate(u) + 0.01 * np.random.default_rng(4).standard_normal(400)
    result = identify(Series({"elbow": (u, y)}), IdentifyOptions(structure=(1, 1, 1)))
    assert len(result.unstable) == 1 and "unstable model: a real pole of modulus 1.01" in result.unstable[0]
    assert result.flags == result.joints["elbow"].flags == result.models.joints["elbow"].linear_stats["flags"]
    assert f"warning: {result.unstable[0]}" in result.lines


@pytest.mark.parametrize("structure, integrator", [((0, 1, 1), ()), ((1, 1, 1), ("slew",))])
def test_a_model_without_free_a_is_written(tmp_path: Path, structure: tuple[int, int, int],
                                           integrator: tuple[str, ...]) -> None:
    """FIR [0 1 1], and [1 1 1] with the pole fixed at 1: no a_se (an empty list was refused on writing)."""
    u, y, _ = simulate(MODELS["slew"])
    result = identify(Series({"slew": (u, y)}), IdentifyOptions(structure=structure, integrator=integrator))
    path = tmp_path / "m.yaml"
    save_models(result.models, path)
    jm = load_models(path).joints["slew"]
    assert jm.linear is not None and jm.linear.structure == structure and "a_se" not in jm.linear_stats
    assert len(jm.linear_stats["b_se"]) == 1 and jm.linear_stats.get("integrator", False) == bool(integrator)
    if integrator:  # the pole at 1 and nothing else
        assert jm.linear.a == (-1.0,)


@pytest.mark.parametrize(
    "series_kw, opts, match",
    [
        ({}, {"max_n": 0}, "max_n 0: must lie in 1..10"),
        ({}, {"structure": (50, 1, 1)}, "structure 50 1 1: need 0 <= n <= 10"),
        ({}, {"gravity": ("elbow",), "form": "absolute"}, "gravity needs the deviation form"),
        ({}, {"integrator": ("wrist",)}, "integrator: joints ['wrist'] are not in the data"),
        ({}, {"coordinates": "motor"}, "coordinates motor needs all of"),
        ({}, {"form": "relative"}, "form: expected one of ['deviation', 'absolute']"),
        ({"sample_time": 0.0}, {}, "sample_time: must be > 0"),
        ({"skip": 1990}, {}, "too short: 10 samples"),
        ({"joints": {"wirst": (np.ones(60), np.ones(60))}}, {}, "the data: 'wirst' not a joint"),
        ({"joints": {"elbow": (np.r_[1.0, np.zeros(59)], np.zeros(59))}}, {},
         "u has 60 samples but y has 59"),
    ],
)
def test_bad_options_and_data_name_the_field(series_kw: dict[str, object], opts: dict[str, object],
                                             match: str) -> None:
    u, y, _ = simulate(MODELS["elbow"])
    kw: dict[str, object] = {"joints": {"elbow": (u, y)}, **series_kw}
    with pytest.raises(IdentificationError) as exc:
        identify(Series(**kw), IdentifyOptions(**opts))  # type: ignore[arg-type]
    assert match in str(exc.value)
    # a caller's own spelling of the options
    if "max_n" in opts:
        with pytest.raises(IdentificationError, match=r"^--max-n 0: must lie"):
            identify(Series(**kw), IdentifyOptions(**opts),  # type: ignore[arg-type]
                     names={"max_n": "--max-n"})
