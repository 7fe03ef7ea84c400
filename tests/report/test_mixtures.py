"""Mixture runs in the benchmark's tables: a generalist recipe chosen on the command line is its own column, and
the leave-one-out table pairs each recipe's runs."""

from __future__ import annotations

import pandas as pd

from uavexp.report import benchmark, mixtures


def _row(run_id: str, world: str, completion: float, seed: int, **kw: str) -> dict:
    row = {"run_id": run_id, "kind": "train", "world": world, "method": "PPO (tuned)", "source": "", "seed": seed,
           "setting": "map_free", "train_worlds": "", "leave_out": "", "variant": "",
           "completion": completion, "completion_lo": completion, "completion_hi": completion}  # fmt: skip
    return row | kw


def test_two_generalist_recipes_keep_their_seeds_apart_and_pair_in_the_leave_one_out_table():
    mix, masked = "urban5 windy", "MaskablePPO (tuned), train.timesteps=1200000"
    frame = pd.DataFrame(
        [
            _row("g0", "urban5", 0.80, 0, train_worlds=mix),  # the experiment file's generalist
            _row("m0", "urban5", 0.90, 0, train_worlds=mix, variant=masked, method=masked),
            _row("m1", "urban5", 0.94, 1, train_worlds=mix, variant=masked, method=masked),
            _row("l0", "urban5", 0.50, 0, train_worlds=mix, leave_out="windy", variant=masked, method=masked),
            _row("e0", "windy", 0.70, 0, kind="eval", source="l0"),
            _row("s0", "windy", 0.95, 0, method="A2C"),  # a specialist
            _row("h", "windy", 0.99, 0, method="oracle", kind="eval"),  # a baseline is no specialist
        ]
    )
    placed = mixtures.place_mixtures(frame)
    table = benchmark.matrix(placed).drop(columns="setting")
    cells = table.set_index(["world", "method"])
    assert cells.loc[("urban5", "generalist"), "seeds"] == 1
    assert cells.loc[("urban5", f"generalist, {masked}"), "seeds"] == 2  # its own column, both its seeds
    assert ("urban5", f"generalist (family left out), {masked}") not in cells.index  # trained there
    assert cells.loc[("windy", f"generalist (family left out), {masked}"), "completion"] == 0.70
    order = [m for m in table["method"].unique()]
    assert order.index("generalist") < order.index(f"generalist, {masked}") < order.index("oracle")
    text = benchmark.leave_one_out_markdown(table)
    (row,) = [line for line in text.splitlines() if line.startswith("| windy")]
    assert row.startswith(f"| windy | {masked} | 70.0 [70.0, 70.0] (1) | not run yet | A2C: 95.0")


def test_a_mixture_column_names_its_plain_column_and_variant():
    for column in (mixtures.GENERALIST, mixtures.LEFT_OUT):
        for variant in ("", "A2C (tuned), memory"):
            name = mixtures.label(column, variant)
            assert (mixtures.plain(name), mixtures.variant_of(name)) == (column, variant)
    assert mixtures.plain("PPO (tuned)") == "" and mixtures.plain("generalistic") == ""
